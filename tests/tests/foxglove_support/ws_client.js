// The official npm Foxglove WebSocket client (@foxglove/ws-protocol's FoxgloveClient over
// the `ws` package, offering `foxglove.websocket.v1` as the Foxglove app's clients do)
// watching a live swarmrank server, for tests/tests/foxglove_ws_protocol.rs.
//
// Usage: node ws_client.js URL REPORT.json   (NODE_PATH: the test dependencies' node_modules)
// Connects (retrying until the server listens, a minute at most), subscribes to every channel
// it is advertised, decodes every message with protobufjs from the channel's advertised
// FileDescriptorSet (as the Foxglove app decodes protobuf channels), and when the server
// closes the connection writes what it saw to REPORT.json and exits.
"use strict";
const fs = require("fs");
const WebSocket = require("ws");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, reportPath] = process.argv.slice(2);
const report = {
  subprotocol: null,
  serverInfo: null,
  channels: [],
  messages: [],
  last: {},
  errors: [],
};
const channels = new Map(); // channel id → { channel, type }
const bySubscription = new Map(); // subscription id → channel id
const deadline = Date.now() + 60_000;

function decoder(channel) {
  if (channel.schemaEncoding !== "protobuf") {
    return null;
  }
  const bytes = Buffer.from(channel.schema, "base64");
  const root = protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(bytes));
  return root.lookupType(channel.schemaName);
}

function onMessage({ subscriptionId, timestamp, data }) {
  const id = bySubscription.get(subscriptionId);
  const { channel, type } = channels.get(id);
  const bytes = Buffer.from(data.buffer, data.byteOffset, data.byteLength);
  report.messages.push({
    topic: channel.topic,
    logTime: timestamp.toString(),
    data: bytes.toString("base64"),
  });
  if (type) {
    try {
      const value = type.toObject(type.decode(bytes), { longs: String, defaults: true });
      report.last[channel.topic] = { logTime: timestamp.toString(), value };
    } catch (e) {
      report.errors.push(`${channel.topic} at ${timestamp}: ${e.message}`);
    }
  }
}

function connect() {
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  let opened = false;
  let refused = false;
  ws.on("open", () => {
    opened = true;
    report.subprotocol = ws.protocol;
  });
  const client = new FoxgloveClient({ ws });
  client.on("error", (e) => {
    if (!opened && e && e.code === "ECONNREFUSED") {
      refused = true; // not listening yet
      return;
    }
    report.errors.push(`client: ${e && e.message ? e.message : e}`);
  });
  client.on("serverInfo", (info) => {
    report.serverInfo = info;
  });
  client.on("advertise", (list) => {
    for (const channel of list) {
      if (channels.has(channel.id)) {
        continue;
      }
      let type = null;
      try {
        type = decoder(channel);
      } catch (e) {
        report.errors.push(`${channel.topic}: schema ${channel.schemaName}: ${e.message}`);
      }
      channels.set(channel.id, { channel, type });
      report.channels.push(channel);
      bySubscription.set(client.subscribe(channel.id), channel.id);
    }
  });
  client.on("message", onMessage);
  client.on("close", () => {
    if (!opened && refused && Date.now() < deadline) {
      setTimeout(connect, 50);
      return;
    }
    fs.writeFileSync(reportPath, JSON.stringify(report));
    process.exit(opened ? 0 : 1);
  });
}

connect();
