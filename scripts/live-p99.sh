#!/usr/bin/env bash
# What a crowd at the live view costs the control loop (target: the round trip's p99 within
# 2x of the run without the live view).
#   scripts/live-p99.sh [ROUNDS] [SECONDS] [VIEWERS]   (defaults 3 rounds of 20 s, 200 viewers)
# BIN_DIR: the folder of sil, plant-sim and controller (default target/release); SIL_ARGS:
# more arguments of both runs (e.g. --rt); CROWD_NICE: the viewers' nice value (default 0; 19
# stands for viewers on another host, whose CPU the plant's host does not pay).
# Each round flies a realtime SIL run without --live, then the same run with --live while
# VIEWERS viewers try to watch it (tests/python/live_viewers.py: those let in subscribe to
# every channel and read everything, those refused try again each second), and prints each
# run's round trip (timing.json round_trip_us) and the live view's counts (summary.json
# live), then the median p99 ratio live / plain. Uses the release binaries in target/release.
# Needs python3 with PyPI websockets.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
secs=${2:-20}
viewers=${3:-200}
bin=${BIN_DIR:-${CARGO_TARGET_DIR:-target}/release}
out=$(mktemp -d /tmp/live-p99.XXXXXX)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# shellcheck disable=SC2206
common=(run --mode realtime --duration "$secs" --quiet ${SIL_ARGS:-})
for ((i = 1; i <= rounds; i++)); do
    # A run that fails its [pass] criteria (a late answer on a loaded host) still measured.
    "$bin/sil" "${common[@]}" --out "$out/plain-$i" >/dev/null || true
    nice -n "${CROWD_NICE:-0}" python3 tests/python/live_viewers.py "ws://127.0.0.1:$port" --viewers "$viewers" \
        >"$out/viewers-$i.json" &
    crowd=$!
    "$bin/sil" "${common[@]}" --live "127.0.0.1:$port" --out "$out/live-$i" >/dev/null || true
    kill -TERM "$crowd" 2>/dev/null || true
    wait "$crowd" || true
done
python3 - "$out" "$rounds" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def rtt(kind, i):
    t = json.load(open(f"{out}/{kind}-{i}/timing.json"))["round_trip_us"]
    return t["p50"], t["p99"], t["count"]
ratios = []
for i in range(1, rounds + 1):
    (a50, a99, an), (b50, b99, bn) = rtt("plain", i), rtt("live", i)
    live = json.load(open(f"{out}/live-{i}/summary.json"))["live"]
    crowd = json.load(open(f"{out}/viewers-{i}.json"))
    ratios.append(b99 / a99)
    passed = [json.load(open(f"{out}/{k}-{i}/summary.json"))["passed"] for k in ("plain", "live")]
    print(f"round {i}: round trip p50 {a50:.0f} -> {b50:.0f} us, p99 {a99:.0f} -> {b99:.0f} us "
          f"(x{b99 / a99:.2f}; {an} / {bn} answers); live: {live['clients']} viewers served, "
          f"{live['refused_connections']} refused, {live['dropped_steps']} steps dropped, "
          f"{live['client_dropped_steps']} dropped for a viewer; the crowd read "
          f"{crowd['messages']} messages; passed {passed[0]} / {passed[1]}")
print(f"median p99 ratio live / plain: {statistics.median(ratios):.2f} over {rounds} rounds ({out})")
PY
