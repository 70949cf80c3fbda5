#!/usr/bin/env python3
"""A crowd of Foxglove WebSocket viewers of `sil run --live` (PyPI `websockets`): the load the
live view's round trip is measured under (scripts/live-p99.sh).

VIEWERS viewers (default 200) connect at once and keep trying until the run ends: a viewer
the server lets in subscribes to every channel and reads every message until the server
closes it; one it refuses (503: all connections taken) tries again after the server's
Retry-After (1 s), as Foxglove's reconnect does. Ends when the server is gone, on SIGTERM,
or after --wait seconds in all. Prints one JSON line: viewers served, refusals, messages and
bytes read.

    python3 tests/python/live_viewers.py ws://127.0.0.1:8765 [--viewers 200] [--wait 600]
"""
import argparse
import asyncio
import json
import signal
import time

import websockets

SUBPROTOCOL = "foxglove.websocket.v1"


class Tally:
    def __init__(self):
        self.served = 0
        self.refused = 0
        self.messages = 0
        self.bytes = 0
        self.up = False
        self.gone = False


async def watch(ws, tally):
    """Subscribes to every advertised channel and reads until the server closes."""
    subscribed = False
    async for m in ws:
        if isinstance(m, bytes):
            tally.messages += m[0] == 0x01
            tally.bytes += len(m)
        elif not subscribed:
            op = json.loads(m)
            if op.get("op") == "advertise":
                subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(op["channels"])]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                subscribed = True


async def viewer(url, tally, deadline):
    while not tally.gone and time.monotonic() < deadline:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None,
                                          open_timeout=30, close_timeout=2)
        except websockets.exceptions.InvalidStatus as e:
            tally.up = True
            tally.refused += 1
            await asyncio.sleep(float(e.response.headers.get("Retry-After", "1")))
            continue
        except ConnectionRefusedError:
            # Nothing listens: not up yet, or the run ended.
            if tally.up:
                tally.gone = True
                return
            await asyncio.sleep(0.05)
            continue
        except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
            await asyncio.sleep(1.0)
            continue
        tally.up = True
        tally.served += 1
        try:
            await watch(ws, tally)
        except (OSError, websockets.exceptions.ConnectionClosed):
            pass
        # Closed by the server: the run ended (or the viewer is asked to go); try again.


async def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("url")
    p.add_argument("--viewers", type=int, default=200)
    p.add_argument("--wait", type=float, default=600.0,
                   help="seconds in all before the crowd gives up")
    a = p.parse_args()
    tally = Tally()
    deadline = time.monotonic() + a.wait
    stop = asyncio.Event()
    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
    crowd = asyncio.gather(*[viewer(a.url, tally, deadline) for _ in range(a.viewers)])
    await asyncio.wait([crowd, asyncio.create_task(stop.wait())],
                       return_when=asyncio.FIRST_COMPLETED)
    crowd.cancel()
    try:
        await crowd
    except asyncio.CancelledError:
        pass
    print(json.dumps({"viewers": a.viewers, "served": tally.served, "refused": tally.refused,
                      "messages": tally.messages, "bytes": tally.bytes}))


if __name__ == "__main__":
    asyncio.run(main())
