#!/usr/bin/env python3
"""A third-party client of the link across hosts, written from docs/link-wire.md alone.

It uses eclipse-zenoh (PyPI) and nothing of ttfs: the envelope and the state are parsed here,
varint by varint, from the layout the document gives, and each tag is checked with the key
derivation it gives.

- Checks the document's worked example first: its bytes decode to the values it states, and
  its tag verifies under the secret it names.
- Opens a zenoh peer session to a plant's gateway (`--connect ENDPOINT`), finds the run by
  the gateway's liveliness token, subscribes to the run's states, and prints `ready` once its
  subscription has reached the gateway.
- Takes every state until the final one, each with the encoding the document names and a tag
  under the run's key (`--link-key FILE`).
- Once the run's folder holds summary.json (`--run-dir DIR`), checks the states against the
  run's trace.csv (every step once, in order, with the trace's values, bit for bit) and the
  republished ones against link.json; prints one JSON line of what it found.

    python3 tests/python/zenoh_client.py --connect tcp/127.0.0.1:7447 --prefix P \
        --link-key link.key --run-dir RUN --document docs/link-wire.md
"""
import argparse
import csv
import hashlib
import hmac
import json
import os
import re
import struct
import sys
import threading
import time

import zenoh

STATE_DIM = 18
FINAL = 1 << 0
TAG_LEN = 32
ENCODING = "application/octet-stream;ttfs-link/1/state"


class Reader:
    """postcard: unsigned LEB128 varints, f64 as 8 bytes little-endian, a string as a varint
    length and its UTF-8 bytes, a bool as one byte 0 or 1, fixed arrays without a length."""

    def __init__(self, data):
        self.data, self.at = data, 0

    def byte(self):
        if self.at >= len(self.data):
            raise ValueError("the envelope ends early")
        b = self.data[self.at]
        self.at += 1
        return b

    def varint(self, bits):
        value, shift = 0, 0
        while True:
            b = self.byte()
            value |= (b & 0x7F) << shift
            if b < 0x80:
                break
            shift += 7
            if shift >= bits + 7:
                raise ValueError("a varint is too long")
        if value >> bits:
            raise ValueError(f"varint {value} overflows u{bits}")
        return value

    def f64(self):
        if self.at + 8 > len(self.data):
            raise ValueError("the envelope ends inside an f64")
        (v,) = struct.unpack_from("<d", self.data, self.at)
        self.at += 8
        return v

    def string(self):
        n = self.varint(64)
        if self.at + n > len(self.data):
            raise ValueError("the envelope ends inside a string")
        s = self.data[self.at : self.at + n].decode("utf-8")
        self.at += n
        return s

    def boolean(self):
        b = self.byte()
        if b > 1:
            raise ValueError(f"bool byte {b}")
        return b == 1


def decode_state_msg(body):
    """The state envelope in `body` (the tag already taken off)."""
    r = Reader(body)
    msg = {
        "prefix": r.string(),
        "sender": r.varint(64),
        "seq": r.varint(64),
        "published_ns": r.varint(64),
        "republished": r.boolean(),
        "step": r.varint(64),
        "t": r.f64(),
        "y": [r.f64() for _ in range(STATE_DIM)],
        "flags": r.varint(32),
    }
    if r.at != len(body):
        raise ValueError(f"{len(body) - r.at} bytes after the state")
    return msg


def run_key(secret, kind, prefix):
    return hmac.new(secret, f"ttfs-link/1/{kind}/{prefix}".encode(), hashlib.sha256).digest()


def open_envelope(payload, key):
    """(body, tagged): the body and whether its tag verified; with a key, an envelope whose
    last 32 bytes are not its tag is refused."""
    if key is None:
        return payload, False
    body, tag = payload[:-TAG_LEN], payload[-TAG_LEN:]
    if len(payload) < TAG_LEN or not hmac.compare_digest(
        hmac.new(key, body, hashlib.sha256).digest(), tag
    ):
        raise ValueError("the tag is not the run's")
    return body, True


def read_secret(path):
    text = open(path).read().strip()
    if not re.fullmatch(r"[0-9a-f]{64}", text):
        raise SystemExit(f"{path} does not hold 64 lower-case hex digits")
    return bytes.fromhex(text)


def document_example(path):
    """The worked example of the document: (its stated values, secret, prefix, bytes)."""
    text = open(path).read()
    m = re.search(r"<!-- state example -->\s*```text\n(.*?)```", text, re.S)
    if not m:
        raise SystemExit(f"{path} has no block after <!-- state example -->")
    values, secret, data = {}, None, bytearray()
    for line in m.group(1).splitlines():
        if line.startswith("secret "):
            secret = bytes.fromhex(line.split()[1])
            continue
        hexpart, _, comment = line.partition("  ")
        data += bytes.fromhex(hexpart)
        field = re.match(r"\s*([a-z_]+(?:\[\d+\])?): (.*)", comment)
        if field:
            values[field.group(1)] = field.group(2)
    return values, secret, bytes(data)


def check_document(path):
    values, secret, data = document_example(path)
    prefix = json.loads(values["prefix"])
    body, _ = open_envelope(data, run_key(secret, "state", prefix))
    msg = decode_state_msg(body)
    for name, stated in values.items():
        m = re.fullmatch(r"y\[(\d+)\]", name)
        got = msg["y"][int(m.group(1))] if m else msg[name]
        want = float(stated) if isinstance(got, float) else json.loads(stated)
        if got != want:
            raise SystemExit(f"the document's example: {name} decodes to {got!r}, it states {stated}")
    return msg


def connect(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return zenoh.open(conf)


def plant_gateways(session):
    """The run prefixes whose plant gateway's liveliness token is on the link."""
    found = []
    for reply in session.liveliness().get("ttfs/*/plant-gateway", timeout=2.0):
        if reply.ok is not None:
            k = str(reply.ok.key_expr)
            found.append(k[len("ttfs/") : -len("/plant-gateway")])
    return found


def trace_rows(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = rows[0]
    col = {name: i for i, name in enumerate(head)}
    names = head[1 : 1 + STATE_DIM]
    return [
        {"step": int(r[col["step"]]), "t": float(r[col["t"]]), "y": [float(r[col[n]]) for n in names]}
        for r in rows[1:]
    ]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="the plant gateway's endpoint, tcp/HOST:PORT")
    ap.add_argument("--prefix", required=True, help="the run's prefix on the plant's host")
    ap.add_argument("--link-key", help="the link's secret: check every tag")
    ap.add_argument("--run-dir", required=True, help="the run's folder (trace.csv, link.json)")
    ap.add_argument("--document", required=True, help="docs/link-wire.md")
    ap.add_argument("--seconds", type=float, default=150.0, help="give up after this long")
    a = ap.parse_args()
    deadline = time.monotonic() + a.seconds
    example = check_document(a.document)

    session = connect(a.connect)
    while a.prefix not in plant_gateways(session):
        if time.monotonic() > deadline:
            raise SystemExit(f"no plant gateway of run {a.prefix} on {a.connect}")
        time.sleep(0.1)
    samples, arrived = [], threading.Event()

    def take(sample):
        samples.append(
            (
                sample.payload.to_bytes(),
                str(sample.encoding),
                str(sample.priority),
                sample.express,
                str(sample.congestion_control),
            )
        )
        arrived.set()

    sub = session.declare_subscriber(f"ttfs/{a.prefix}/state", take)
    # A round trip to the gateway after the declaration: the gateway has the subscription
    # before it answers, so the run's first state comes here too.
    plant_gateways(session)
    print("ready", flush=True)

    key = run_key(read_secret(a.link_key), "state", a.prefix) if a.link_key else None
    states, done, seen = [], False, 0
    while not done:
        if time.monotonic() > deadline:
            raise SystemExit(f"no final state within {a.seconds} s ({len(states)} states)")
        arrived.wait(0.1)
        arrived.clear()
        while seen < len(samples):
            payload, encoding, priority, express, congestion = samples[seen]
            seen += 1
            if encoding != ENCODING:
                raise SystemExit(f"state {seen} declares encoding {encoding!r}, not {ENCODING!r}")
            body, tagged = open_envelope(payload, key)
            msg = decode_state_msg(body)
            msg.update(tagged=tagged, priority=priority, express=express, congestion=congestion)
            if not states:
                msg["hex"] = payload.hex()
            states.append(msg)
            done = done or (msg["flags"] & FINAL != 0 and not msg["republished"])
    sub.undeclare()
    session.close()

    summary_json = os.path.join(a.run_dir, "summary.json")
    while not os.path.exists(summary_json):
        if time.monotonic() > deadline:
            raise SystemExit(f"the run wrote no {summary_json}")
        time.sleep(0.1)
    rows = trace_rows(os.path.join(a.run_dir, "trace.csv"))
    link = json.load(open(os.path.join(a.run_dir, "link.json")))

    fresh = [s for s in states if not s["republished"]]
    again = [s for s in states if s["republished"]]
    problems = []
    if [s["step"] for s in fresh] != [r["step"] for r in rows]:
        problems.append(
            f"the fresh states' steps {fresh[0]['step']}..{fresh[-1]['step']} ({len(fresh)}) "
            f"are not the trace's {rows[0]['step']}..{rows[-1]['step']} ({len(rows)})"
        )
    for s, r in zip(fresh, rows):
        if (s["t"], s["y"]) != (r["t"], r["y"]):
            problems.append(f"state {s['step']} is not the trace's row: {s['y']} vs {r['y']}")
            break
    previous = None
    for s in states:
        if s["republished"]:
            same = previous is not None and (s["step"], s["t"], s["y"]) == (
                previous["step"],
                previous["t"],
                previous["y"],
            )
            if not same or s["published_ns"] <= previous["published_ns"]:
                problems.append(f"republished state {s['step']} does not repeat the one before it")
        previous = s
    seqs = [s["seq"] for s in states]
    gaps = sum(1 for x, y in zip(seqs, seqs[1:]) if y != x + 1)
    if link.get("states_sent") != len(fresh) or link.get("states_republished") != len(again):
        problems.append(
            f"link.json counts {link.get('states_sent')} states sent and "
            f"{link.get('states_republished')} republished; {len(fresh)} and {len(again)} came"
        )
    print(
        json.dumps(
            {
                "states": len(fresh),
                "republished": len(again),
                "republished_steps": [s["step"] for s in again],
                "first_step": fresh[0]["step"],
                "last_step": fresh[-1]["step"],
                "trace_rows": len(rows),
                "seq_gaps": gaps,
                "senders": len({s["sender"] for s in states}),
                "prefixes": sorted({s["prefix"] for s in states}),
                "all_tagged": all(s["tagged"] for s in states),
                "encoding": ENCODING,
                "priorities": sorted({s["priority"] for s in states}),
                "express": sorted({s["express"] for s in states}),
                "congestion": sorted({s["congestion"] for s in states}),
                "example_step": example["step"],
                "first_envelope": states[0]["hex"],
                "problems": problems,
            }
        )
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
