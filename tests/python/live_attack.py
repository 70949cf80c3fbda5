#!/usr/bin/env python3
"""A hostile client of `sil run --live` (PyPI `websockets` for the viewers), for the tests.

Waits until the server is up, makes one attack, then connects a well-behaved viewer and checks
that it is served (serverInfo, advertise and steps of /state). ATTACK is one of:

- `big`: a viewer sends a 60 MB subscribe; the server must close it;
- `handshakes`: 300 connections send half an HTTP request and hold; the server must close
  every one;
- `flood`: 1100 connections that send nothing (above the plant's `ulimit -n 1024`); the server
  must close every one; after the viewer, the flood starts again and lasts to the run's end
  (closed sockets are opened again until the server is gone);
- `subscriptions`: a viewer subscribes /state under as many ids as fit in one message below
  the size limit, then sends one subscribe of 200 000 ids (a message above it);
- `viewers`: 200 viewers connect at once.

Prints one JSON line with what it saw.

    python3 tests/python/live_attack.py ws://127.0.0.1:8765 flood
"""
import asyncio
import json
import resource
import select
import socket
import struct
import sys
import time

import websockets

SUBPROTOCOL = "foxglove.websocket.v1"
WATCHDOG = 90.0


def log(what):
    print(f"{time.monotonic():.3f} {what}", file=sys.stderr, flush=True)


def host_port(url):
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    return host, int(port)


async def viewer(url, steps=10, wait=WATCHDOG):
    """A viewer that retries until it is let in; returns what it got."""
    deadline = time.monotonic() + wait
    refused = 0
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None,
                                          open_timeout=30)
            break
        except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake,
                websockets.exceptions.ConnectionClosed):
            refused += 1
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    channels = {}
    while not channels:
        m = json.loads(await ws.recv())
        if m["op"] == "advertise":
            channels = {c["topic"]: c["id"] for c in m["channels"]}
    await ws.send(json.dumps({"op": "subscribe",
                              "subscriptions": [{"id": 1, "channelId": channels["/state"]}]}))
    got = []
    async for m in ws:
        if isinstance(m, bytes) and m[0] == 0x01:
            # A /state message: its log time.
            got.append(struct.unpack_from("<Q", m, 5)[0])
            if len(got) >= steps:
                break
    await ws.close()
    return {"steps": len(got), "retries": refused}


async def served(url):
    """A viewer after the attack: served when it got steps."""
    v = await viewer(url)
    return v["steps"] >= 10


def wait_up(url):
    host, port = host_port(url)
    deadline = time.monotonic() + 60
    while True:
        try:
            socket.create_connection((host, port), timeout=5).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def open_sockets(url, n, first=b""):
    host, port = host_port(url)
    socks = []
    for _ in range(n):
        try:
            s = socket.create_connection((host, port), timeout=10)
        except OSError:
            continue
        if first:
            try:
                s.sendall(first)
            except OSError:
                pass
        socks.append(s)
    return socks


def readable(socks, timeout):
    """The sockets of socks with something to read (or closed), after at most timeout s
    (poll: select() stops at descriptor 1024)."""
    if not socks:
        time.sleep(timeout)
        return []
    p = select.poll()
    by_fd = {s.fileno(): s for s in socks}
    for fd in by_fd:
        p.register(fd, select.POLLIN | select.POLLHUP | select.POLLERR)
    return [by_fd[fd] for fd, _ in p.poll(timeout * 1000)]


def wait_closed(socks, limit=WATCHDOG):
    """Waits (a watchdog, not a measure) until the server closed each socket; returns how many
    it left open."""
    open_ = list(socks)
    deadline = time.monotonic() + limit
    while open_ and time.monotonic() < deadline:
        for s in readable(open_, 0.5):
            try:
                data = s.recv(65536)
            except OSError:
                data = b""
            if not data:
                open_.remove(s)
                s.close()
    for s in open_:
        s.close()
    return len(open_)


def server_gone(url):
    host, port = host_port(url)
    try:
        socket.create_connection((host, port), timeout=10).close()
        return False
    except ConnectionRefusedError:
        return True
    except OSError:
        return False


def flood_to_the_end(url, n):
    """Holds n silent connections, opening again those the server closes, until it is gone."""
    socks = open_sockets(url, n)
    rounds = 0
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        rounds += 1
        for s in readable(socks, 0.2):
            try:
                data = s.recv(65536)
            except OSError:
                data = b""
            if not data:
                socks.remove(s)
                s.close()
        if server_gone(url):
            break
        socks += open_sockets(url, n - len(socks))
    for s in socks:
        s.close()
    return rounds


async def attack(url, name):
    found = {"attack": name}
    if name == "big":
        ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        entry = '{"id":1,"channelId":1},'
        big = '{"op":"subscribe","subscriptions":[' + entry * (60_000_000 // len(entry)) + \
            '{"id":1,"channelId":1}]}'
        found["bytes"] = len(big)
        code = None
        try:
            await ws.send(big)
            await asyncio.wait_for(ws.wait_closed(), WATCHDOG)
            code = ws.close_code
        except (OSError, websockets.exceptions.ConnectionClosed) as e:
            code = getattr(getattr(e, "rcvd", None), "code", None)
        found["closed"] = ws.close_code is not None or code is not None
        found["close_code"] = code
    elif name == "handshakes":
        socks = open_sockets(url, 300, b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n")
        found["opened"] = len(socks)
        found["left_open"] = wait_closed(socks)
    elif name == "flood":
        soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(max(soft, 4096), hard), hard))
        socks = open_sockets(url, 1100)
        found["opened"] = len(socks)
        found["left_open"] = wait_closed(socks)
    elif name == "subscriptions":
        ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        state = None
        while state is None:
            m = json.loads(await ws.recv())
            if m["op"] == "advertise":
                state = next(c["id"] for c in m["channels"] if c["topic"] == "/state")
        entries, size, i = [], 60, 0
        while size < 60_000:
            e = {"id": i, "channelId": state}
            size += len(json.dumps(e)) + 2
            entries.append(e)
            i += 1
        found["asked"] = len(entries)
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": entries}))
        complaint, ids = None, {}
        async for m in ws:
            if isinstance(m, str):
                s = json.loads(m)
                if s.get("op") == "status" and s["level"] == 2:
                    complaint = s["message"]
                continue
            if m[0] == 0x01:
                sub, log_time = struct.unpack_from("<IQ", m, 1)
                ids.setdefault(log_time, set()).add(sub)
                if len(ids) >= 3:
                    break
        # The second of three steps is whole.
        found["ids_per_step"] = len(ids[sorted(ids)[1]])
        found["complaint"] = complaint
        many = json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": state} for i in range(200_000)]})
        found["bytes"] = len(many)
        # Unsubscribed first, so that the server is not waiting on a viewer that reads nothing
        # while it sends.
        await ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": list(range(64))}))
        try:
            await ws.send(many)
            await asyncio.wait_for(ws.wait_closed(), WATCHDOG)
        except (OSError, websockets.exceptions.ConnectionClosed):
            pass
        found["close_code"] = ws.close_code
    elif name == "viewers":
        async def one():
            try:
                ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None,
                                              open_timeout=60)
                return ws
            except websockets.exceptions.InvalidStatus as e:
                return e.response.status_code
            except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
                return None
        got = await asyncio.gather(*[one() for _ in range(200)])
        log(f"200 viewers: {sum(isinstance(g, int) for g in got)} refused")
        found["served"] = sum(not isinstance(g, int) and g is not None for g in got)
        found["busy"] = sum(g == 503 for g in got)
        await asyncio.gather(*[g.close() for g in got if not isinstance(g, int) and g is not None])
    else:
        raise SystemExit(f"no attack {name!r}: big, handshakes, flood, subscriptions, viewers")
    log("attack done")
    found["served_after"] = await served(url)
    if name == "flood":
        found["flood_rounds_to_the_end"] = flood_to_the_end(url, 1100)
    return found


def main():
    url, name = sys.argv[1], sys.argv[2]
    wait_up(url)
    print(json.dumps(asyncio.run(attack(url, name))))


if __name__ == "__main__":
    sys.exit(main())
