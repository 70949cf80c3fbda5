#!/usr/bin/env python3
"""A Foxglove WebSocket viewer of `sil run --live` (PyPI `websockets`), for the tests.

Connects with the foxglove.websocket.v1 subprotocol (retrying until the server is up), reads
serverInfo and the advertised channels, subscribes to every channel, decodes each message by
its channel's protobuf schema (PyPI `protobuf`, `run_log_pb.py`), checks that it sets every
field of it, and follows TOPIC:

- `--steps N`: until the stream ends or N steps arrived in a row; prints the longest run of
  consecutive steps, the first and last step and the gaps;
- `--junk K --leave-after M`: after M messages, sends K messages a read-only server must
  ignore (a client advertise, a client publish, a parameter request, text that is not JSON),
  waits for the warnings they bring and disconnects in the middle of the run.

    python3 tests/python/live_client.py ws://127.0.0.1:8765 --topic /state --steps 100
"""
import argparse
import asyncio
import base64
import json
import struct
import sys
import time

import websockets

from run_log_pb import message_class, not_as_declared

SUBPROTOCOL = "foxglove.websocket.v1"


async def connect(url, wait):
    deadline = time.monotonic() + wait
    while True:
        try:
            return await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        except (OSError, websockets.exceptions.InvalidHandshake):
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.02)


async def run(a):
    ws = await connect(a.url, a.wait)
    if ws.subprotocol != SUBPROTOCOL:
        raise SystemExit(f"the server chose subprotocol {ws.subprotocol!r}")
    info, channels = None, {}
    while not channels:
        m = json.loads(await ws.recv())
        if m["op"] == "serverInfo":
            info = m
        elif m["op"] == "advertise":
            channels = {c["topic"]: c for c in m["channels"]}
    ch = channels[a.topic]
    # Every channel carries its protobuf schema, and each message it sends decodes by it with
    # every field set: the viewer subscribes to every channel (TOPIC as subscription 7) and
    # checks them all.
    classes, topic_of = {}, {}
    subscriptions = [{"id": 7, "channelId": ch["id"]}]
    for i, c in enumerate(sorted(channels.values(), key=lambda c: c["id"])):
        sub = 7 if c["id"] == ch["id"] else 100 + i
        if sub != 7:
            subscriptions.append({"id": sub, "channelId": c["id"]})
        if (c["encoding"], c["schemaEncoding"]) != ("protobuf", "protobuf"):
            raise SystemExit(f"{c['topic']} is {c['encoding']} with a {c['schemaEncoding']} schema")
        classes[sub] = message_class(base64.b64decode(c["schema"]), c["schemaName"])
        topic_of[sub] = c["topic"]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
    invalid, validated = [], {}
    steps, statuses, sent = [], [], 0
    best = run_len = 0
    try:
        async for m in ws:
            if isinstance(m, str):
                s = json.loads(m)
                if s.get("op") == "status":
                    statuses.append(s)
                    if a.junk and sent and sum(x["level"] == 1 for x in statuses) >= sent:
                        break
                continue
            if m[0] != 0x01:
                continue
            sub, log_time = struct.unpack_from("<IQ", m, 1)
            data = classes[sub].FromString(m[13:])
            wrong = not_as_declared(data)
            validated[topic_of[sub]] = validated.get(topic_of[sub], 0) + 1
            if wrong and len(invalid) < 10:
                invalid.append(f"{topic_of[sub]} at {log_time} ns: {', '.join(wrong)}")
            if sub != 7:
                continue
            step = data.step
            run_len = run_len + 1 if steps and step == steps[-1] + 1 else 1
            best = max(best, run_len)
            steps.append(step)
            if a.junk and not sent and len(steps) >= a.leave_after:
                await ws.send(json.dumps({"op": "clientAdvertise", "channels": [
                    {"id": 1, "topic": "/command", "encoding": "json", "schemaName": "x"}]}))
                await ws.send(b"\x01\x01\x00\x00\x00" + b'{"nu1": 100}')
                await ws.send(json.dumps({"op": "setParameters", "parameters": []}))
                await ws.send("not json")
                sent = 4
            if a.steps and best >= a.steps:
                break
    except websockets.exceptions.ConnectionClosed:
        pass
    await ws.close()
    gaps = [(p, q) for p, q in zip(steps, steps[1:]) if q != p + 1]
    print(json.dumps({
        "server": info and info.get("name"), "capabilities": info and info.get("capabilities"),
        "topics": sorted(channels), "messages": len(steps), "consecutive": best,
        "first": steps[0] if steps else None, "last": steps[-1] if steps else None,
        "gaps": gaps[:10], "sent": sent, "validated": validated, "invalid": invalid,
        "warnings": sum(s["level"] == 1 for s in statuses),
    }))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("--topic", default="/state")
    p.add_argument("--steps", type=int, default=0)
    p.add_argument("--junk", action="store_true")
    p.add_argument("--leave-after", type=int, default=20)
    p.add_argument("--wait", type=float, default=60.0, help="seconds to wait for the server")
    asyncio.run(run(p.parse_args()))


if __name__ == "__main__":
    sys.exit(main())
