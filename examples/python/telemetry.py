#!/usr/bin/env python3
"""Live telemetry of a running ttfs SIL: subscribes to <prefix>/state and <prefix>/command.

Start a run (`target/release/sil run --mode realtime --out out/live`), then:

    python3 examples/python/telemetry.py --prefix "$(cat out/live/prefix)"

It prints one line per state and per command as they arrive, and, when the plant's final state
(or --seconds) is reached, one JSON summary line: the steps seen, whether they were in order
without gaps, and how many commands arrived. Needs the iceoryx2 package of the 0.10 line, like
the Rust crate: `python3 -m pip install "iceoryx2>=0.10,<0.11"`.

The message layouts below mirror `msgs::State` and `msgs::Command` (`#[repr(C)]`, fixed size);
the type names are the ones the Rust side registers, so iceoryx2 checks that both agree.
"""

import argparse
import ctypes
import json
import sys
import time

import iceoryx2 as iox2

STATE_DIM = 18
FINAL = 1 << 0  # msgs::state_flags::FINAL


class State(ctypes.Structure):
    """msgs::State: the plant's state at step `step`, time `t = step * dt`."""

    _fields_ = [
        ("step", ctypes.c_uint64),
        ("t", ctypes.c_double),
        ("y", ctypes.c_double * STATE_DIM),
        ("published_ns", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ttfs::State"


class Command(ctypes.Structure):
    """msgs::Command: the controller's answer to one state."""

    _fields_ = [
        ("answers_step", ctypes.c_uint64),
        ("nu", ctypes.c_double * 3),
        ("u", ctypes.c_double * 6),
        ("state_published_ns", ctypes.c_uint64),
        ("received_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("published_ns", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("policy_hash", ctypes.c_uint32),
        ("estimate", ctypes.c_double * STATE_DIM),
    ]

    @staticmethod
    def type_name() -> str:
        return "ttfs::Command"


assert ctypes.sizeof(State) == 8 + 8 + 8 * STATE_DIM + 8 + 4 + 4
assert ctypes.sizeof(Command) == 8 + 8 * 9 + 4 * 8 + 4 + 4 + 8 * STATE_DIM


def subscribe(node, name, payload):
    """A subscriber on the run's existing service `name` (the plant creates it)."""
    service = (
        node.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .open()
    )
    return service.subscriber_builder().create()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prefix", required=True, help="the run's prefix (the `prefix` file of its out folder)")
    ap.add_argument("--seconds", type=float, default=60.0, help="give up after this long [s]")
    ap.add_argument("--quiet", action="store_true", help="print only the summary line")
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    deadline = time.monotonic() + args.seconds
    # The plant creates the services when it starts; wait for them.
    while True:
        try:
            states = subscribe(node, f"{args.prefix}/state", State)
            commands = subscribe(node, f"{args.prefix}/command", Command)
            break
        except Exception as e:  # the service does not exist yet
            if time.monotonic() > deadline:
                print(f"telemetry: no run with prefix {args.prefix!r}: {e}", file=sys.stderr)
                return 1
            time.sleep(0.05)

    steps = []
    n_commands = 0
    final = False
    while not final and time.monotonic() < deadline:
        got = False
        while (sample := states.receive()) is not None:
            s = sample.payload().contents
            steps.append(s.step)
            final = final or bool(s.flags & FINAL)
            if not args.quiet:
                print(f"state   k={s.step:6d} t={s.t:8.3f} s  x1={s.y[0]:+9.4f} y1={s.y[1]:+9.4f} "
                      f"l12={s.y[12]:8.4f} m  flags={s.flags}", flush=True)
            sample.delete()
            got = True
        while (sample := commands.receive()) is not None:
            c = sample.payload().contents
            n_commands += 1
            if not args.quiet:
                print(f"command k={c.answers_step:6d} nu=({c.nu[0]:+.3f}, {c.nu[1]:+.3f}, {c.nu[2]:+.3f}) V  "
                      f"compute {c.compute_ns / 1e3:.1f} us  policy {c.policy_hash:08x}", flush=True)
            sample.delete()
            got = True
        if not got:
            time.sleep(0.001)

    in_order = all(b == a + 1 for a, b in zip(steps, steps[1:]))
    print(json.dumps({
        "prefix": args.prefix,
        "states": len(steps),
        "first_step": steps[0] if steps else None,
        "last_step": steps[-1] if steps else None,
        "in_order_without_gaps": in_order,
        "final_state_seen": final,
        "commands": n_commands,
    }), flush=True)
    return 0 if steps and in_order else 1


if __name__ == "__main__":
    sys.exit(main())
