#!/usr/bin/env python3
"""Reads a run's run.mcap with the official MCAP reader and its protobuf decoder (PyPI `mcap`
and `mcap-protobuf-support`) and checks it against the run's trace.csv and summary.json:

- every channel's schema is protobuf, and every message decodes by the schema in the file with
  every field set and no other (`run_log_pb.py`);
- /state has one sample per trace row, and each equals the row of the same step, bit for bit;
- the envelope exits and returns on /events are at the steps where the trace's flags change,
  and the first exit is summary.json's envelope.first_exit_step;
- /policy_swaps (and a policy_swap event each) are at the steps where summary.json's
  policy_swaps puts them, with the same hash and outcome;
- /summary is summary.json;
- the messages are in log-time order in the file.

Prints one JSON line with what it found; exits 1 with the reasons when a check fails.

    python3 tests/python/check_mcap.py OUT_DIR
"""
import csv
import json
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from run_log_pb import not_as_declared, to_dict

STATE = ["x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3",
         "l12", "l23", "l13", "l12dot", "l23dot", "l13dot"]
TETHER_OUT, SATELLITE_OUT = 1 << 4, 1 << 5


def main(out: Path) -> int:
    failures = []
    rows = list(csv.DictReader(open(out / "trace.csv", newline="")))
    summary = json.load(open(out / "summary.json"))
    by_topic = {}
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if schema is None or schema.encoding != "protobuf":
                failures.append(f"{channel.topic} has no protobuf schema")
                break
            wrong = not_as_declared(decoded)
            if wrong and len(failures) < 20:
                failures.append(f"{channel.topic} message of log time {message.log_time}: "
                                f"{', '.join(wrong)}")
            by_topic.setdefault(channel.topic, []).append((message.log_time, to_dict(decoded)))

    # In file order, as a streaming reader meets them, the log times never go back.
    with open(out / "run.mcap", "rb") as f:
        last = None
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if last is not None and message.log_time < last[0]:
                failures.append(f"{channel.topic} at {message.log_time} ns comes after "
                                f"{last[1]} at {last[0]} ns in the file")
                break
            last = (message.log_time, channel.topic)

    state = by_topic.get("/state", [])
    if len(state) != len(rows):
        failures.append(f"/state has {len(state)} samples, the trace {len(rows)} rows")
    for (log_time, s), row in zip(state, rows):
        step = int(row["step"])
        if s["step"] != step:
            failures.append(f"/state sample of step {s['step']} where the trace has step {step}")
            break
        if log_time != round(float(row["t"]) * 1e9):
            failures.append(f"step {step}: log time {log_time} is not t = {row['t']} s")
            break
        bad = [k for k in ["t"] + STATE if s[k] != float(row[k])]
        if bad:
            failures.append(f"step {step}: /state differs from the trace in {bad}")
            break

    events = [d for _, d in by_topic.get("/events", [])]
    # Envelope edges in the trace.
    edges = []
    prev = 0
    for row in rows:
        flags = int(row["flags"])
        for bit, name in ((TETHER_OUT, "tether"), (SATELLITE_OUT, "satellite")):
            if (flags ^ prev) & bit:
                kind = f"{name}_envelope_{'exit' if flags & bit else 'return'}"
                edges.append((int(row["step"]), kind))
        prev = flags
    logged = [(e["step"], e["kind"]) for e in events if "envelope" in e["kind"]]
    if logged != edges:
        failures.append(f"envelope events {logged} where the trace changes at {edges}")
    first_exit = next((s for s, k in logged if k.endswith("_exit")), None)
    if first_exit != summary["envelope"]["first_exit_step"]:
        failures.append(
            f"first envelope exit event at step {first_exit}, summary.json says "
            f"{summary['envelope']['first_exit_step']}")

    swaps = [d for _, d in by_topic.get("/policy_swaps", [])]
    want = [(s["at_step"], s["hash"], s["outcome"]) for s in summary["policy_swaps"]]
    got = [(s["step"] if s["landed"] else None, s["hash"] or None, s["outcome"]) for s in swaps]
    if got != want:
        failures.append(f"/policy_swaps {got}, summary.json's policy_swaps {want}")
    swap_events = [e["step"] for e in events if e["kind"] == "policy_swap"]
    if swap_events != [s["at_step"] for s in summary["policy_swaps"]]:
        failures.append(f"policy_swap events at steps {swap_events}")

    summaries = [d for _, d in by_topic.get("/summary", [])]
    if len(summaries) != 1 or json.loads(summaries[0]["summary"]) != summary:
        failures.append("/summary is not summary.json")

    found = {
        "topics": {t: len(v) for t, v in sorted(by_topic.items())},
        "state_samples": len(state),
        "envelope_events": logged,
        "swaps": got,
        "failures": failures,
    }
    print(json.dumps(found))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
