// Decodes the last message of every protobuf topic of a recording as the Foxglove app decodes
// protobuf channels: with protobufjs, from the channel's FileDescriptorSet. For
// tests/tests/recording_metadata.rs.
//
// Usage: node decode.js < metadata.py's JSON
// Prints one JSON object: per protobuf topic, its message type's field names (in schema
// order) and the last message decoded (64-bit integers as strings, NaN as "NaN").
"use strict";
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const input = JSON.parse(require("fs").readFileSync(0, "utf8"));
const out = {};
for (const [topic, t] of Object.entries(input.topics)) {
  if (t.schema_encoding !== "protobuf") continue;
  const set = descriptor.FileDescriptorSet.decode(Buffer.from(t.schema_data, "base64"));
  const type = protobuf.Root.fromDescriptor(set).lookupType(t.schema);
  const message = type.decode(Buffer.from(t.last, "base64"));
  const value = type.toObject(message, { longs: String, defaults: true, arrays: true });
  out[topic] = { fields: type.fieldsArray.map((f) => f.name), value };
}
console.log(JSON.stringify(out, (_, v) => (typeof v === "number" && isNaN(v) ? "NaN" : v)));
