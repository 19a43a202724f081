"""Subscribes with roslibpy (a real rosbridge client) to every topic given and checks every
message received against ROS 2's own message definitions (rosbags' type store): each field
present, none extra, every value of its field's type (ints in range, floats, bools, strings,
sequences and fixed arrays of the right element type).

Usage: checker.py URL STORE REPORT TOPIC=TYPE...  (STORE: e.g. ros2_jazzy)
Prints `SUBSCRIBED` once subscribed; then reads `EXPECT N` on stdin and waits (at most 30 s)
until N messages arrived, and writes REPORT: {"topics": {topic: {"type", "count",
"errors"}}, "total": n}.
"""

import base64
import json
import sys
import threading
import time

import roslibpy
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "byte": (0, 2**8 - 1),
    "char": (0, 2**8 - 1), "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1),
}


class Checker:
    def __init__(self, store):
        self.ts = get_typestore(getattr(Stores, store.upper()))

    def check(self, type_name, value, path, errors):
        if type_name not in self.ts.fielddefs:
            errors.append(f"{path}: unknown type {type_name}")
            return
        if not isinstance(value, dict):
            errors.append(f"{path}: {type_name} is not an object: {value!r:.80}")
            return
        fields = self.ts.fielddefs[type_name][1]
        names = [f[0] for f in fields]
        for extra in sorted(set(value) - set(names)):
            errors.append(f"{path}.{extra}: no such field in {type_name}")
        for name, desc in fields:
            if name not in value:
                errors.append(f"{path}.{name}: missing ({type_name})")
            else:
                self.field(desc, value[name], f"{path}.{name}", errors)

    def field(self, desc, v, path, errors):
        kind, rest = desc
        if kind == Nodetype.BASE:
            self.base(rest[0], v, path, errors)
        elif kind == Nodetype.NAME:
            self.check(rest, v, path, errors)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            elem, n = rest
            if elem[0] == Nodetype.BASE and elem[1][0] in ("uint8", "char", "byte") and isinstance(v, str):
                try:
                    data = base64.b64decode(v, validate=True)
                except ValueError:
                    errors.append(f"{path}: not base64")
                    return
                if kind == Nodetype.ARRAY and len(data) != n:
                    errors.append(f"{path}: {len(data)} bytes, want {n}")
                return
            if not isinstance(v, list):
                errors.append(f"{path}: not a list: {v!r:.80}")
                return
            if kind == Nodetype.ARRAY and len(v) != n:
                errors.append(f"{path}: {len(v)} elements, want {n}")
            for i, e in enumerate(v):
                self.field(elem, e, f"{path}[{i}]", errors)
        else:
            errors.append(f"{path}: unhandled field kind {kind}")

    def base(self, t, v, path, errors):
        if t == "bool":
            ok = isinstance(v, bool)
        elif t in INT_RANGES:
            lo, hi = INT_RANGES[t]
            ok = isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi
        elif t in ("float32", "float64"):
            ok = isinstance(v, float)
        elif t in ("string", "wstring"):
            ok = isinstance(v, str)
        else:
            errors.append(f"{path}: unhandled primitive {t}")
            return
        if not ok:
            errors.append(f"{path}: {v!r:.80} is not a {t}")


def main():
    url, store, report_path = sys.argv[1:4]
    topics = dict(a.split("=", 1) for a in sys.argv[4:])
    checker = Checker(store)
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    ros = roslibpy.Ros(host=host, port=int(port))
    ros.run(timeout=20)
    lock = threading.Lock()
    seen = {t: {"type": ty, "count": 0, "errors": []} for t, ty in topics.items()}
    subs = []
    for topic, type_name in topics.items():
        def on_msg(msg, topic=topic, type_name=type_name):
            errors = []
            checker.check(type_name, msg, topic, errors)
            with lock:
                seen[topic]["count"] += 1
                seen[topic]["errors"].extend(errors[:20])
        t = roslibpy.Topic(ros, topic, type_name)
        t.subscribe(on_msg)
        subs.append(t)
    print("SUBSCRIBED", flush=True)
    line = sys.stdin.readline().split()
    expect = int(line[1]) if len(line) == 2 and line[0] == "EXPECT" else -1
    end = time.time() + 30
    while time.time() < end:
        with lock:
            total = sum(s["count"] for s in seen.values())
        if total >= expect:
            break
        time.sleep(0.02)
    time.sleep(0.2)  # anything beyond the expected count shows as a surplus
    with lock:
        total = sum(s["count"] for s in seen.values())
        report = {"topics": seen, "total": total}
    with open(report_path, "w") as f:
        json.dump(report, f, indent=1)
    for t in subs:
        t.unsubscribe()
    ros.terminate()


if __name__ == "__main__":
    main()
