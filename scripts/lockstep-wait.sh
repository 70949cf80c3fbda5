#!/usr/bin/env bash
# How fast is a lockstep SIL with each waiting strategy, and what does it cost?
#   scripts/lockstep-wait.sh [ROUNDS] [EXTRA SIL ARGS...]     (default 5 rounds)
# Runs `sil run` (lockstep, the default 100 s deployment with the shipped policies) with
# `--wait spin` (the default), `--busy-poll` and `--wait event`, interleaved ROUNDS times so
# that all three see the same machine, and prints each run's plant loop wall time
# (summary.json plant_loop_wall_s) and CPU time (the run's processes, from getrusage), then the
# medians and the ratios of the medians against --busy-poll (target: spin <= 1.3x).
# Uses the release binaries in target/release (build them with the README's first command).
# Needs python3.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-5}
shift || true
bin=${CARGO_TARGET_DIR:-target}/release
out=$(mktemp -d /tmp/lockstep-wait.XXXXXX)
python3 - "$bin/sil" "$out" "$rounds" "$@" <<'PY'
import json, resource, statistics, subprocess, sys
sil, out, rounds, extra = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
modes = {"spin": ["--wait", "spin"], "busy-poll": ["--busy-poll"], "event": ["--wait", "event"]}
wall = {m: [] for m in modes}
cpu = {m: [] for m in modes}
def cpu_s():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime
for i in range(1, rounds + 1):
    for m, flags in modes.items():
        d = f"{out}/{m}-{i}"
        before = cpu_s()
        subprocess.run([sil, "run", "--quiet", "--out", d, *flags, *extra], check=True)
        used = cpu_s() - before
        s = json.load(open(f"{d}/summary.json"))
        t = json.load(open(f"{d}/timing.json"))["conditions"]["wait"]
        assert t == m, f"{d}: ran with --wait {t}, not {m}"
        w = s["plant_loop_wall_s"]
        wall[m].append(w)
        cpu[m].append(used)
        print(f"round {i} {m:9}: plant loop {w:.3f} s, CPU {used:.3f} s ({s['steps']} steps)")
med = {m: statistics.median(v) for m, v in wall.items()}
cmed = {m: statistics.median(v) for m, v in cpu.items()}
for m in modes:
    print(f"median {m:9}: plant loop {med[m]:.3f} s ({med[m] / med['busy-poll']:.2f}x busy-poll), "
          f"CPU {cmed[m]:.3f} s")
print(f"{rounds} interleaved rounds, files in {out}")
PY
