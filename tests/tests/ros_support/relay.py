"""A minimal rosbridge v2 relay for the ROS client test (tests/tests/ros_client.rs).

Accepts WebSocket clients on 127.0.0.1:PORT; `advertise` records a topic's type, `publish`
goes to every client subscribed to the topic (as rosbridge sends it: {"op": "publish",
"topic": ..., "msg": ...}), `subscribe`/`unsubscribe` (un)register a client. It fills in no
defaults and converts nothing, so a subscriber sees the publisher's message exactly.

Prints `READY` once listening, then one JSON line per advertise and subscribe, on stdout.
"""

import asyncio
import json
import sys

import websockets

subscribers = {}  # topic -> set of connections


def say(obj):
    print(json.dumps(obj), flush=True)


async def serve(ws):
    try:
        async for text in ws:
            try:
                m = json.loads(text)
            except ValueError:
                say({"op": "bad", "text": text[:200]})
                continue
            op, topic = m.get("op"), m.get("topic")
            if op == "advertise":
                say({"op": "advertise", "topic": topic, "type": m.get("type")})
            elif op == "subscribe":
                subscribers.setdefault(topic, set()).add(ws)
                say({"op": "subscribe", "topic": topic, "type": m.get("type")})
            elif op == "unsubscribe":
                subscribers.get(topic, set()).discard(ws)
            elif op == "publish":
                out = json.dumps({"op": "publish", "topic": topic, "msg": m.get("msg")})
                for sub in list(subscribers.get(topic, ())):
                    try:
                        await sub.send(out)
                    except websockets.ConnectionClosed:
                        subscribers[topic].discard(sub)
    except websockets.ConnectionClosed:
        pass
    finally:
        for subs in subscribers.values():
            subs.discard(ws)


async def main(port):
    async with websockets.serve(serve, "127.0.0.1", port, max_size=None):
        print("READY", flush=True)
        await asyncio.Future()


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1])))
