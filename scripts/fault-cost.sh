#!/usr/bin/env bash
# What a faulted sample costs against a fault-free one: the 100 s deployment with the fixed
# settings of campaigns/faults.toml (the navigation filter, 1 m/s^2 and 12 V, latch valves, the
# ride; the detector on, as by default), flown by `plant-sim simulate` with the shipped policies
# (PD + SAC, the faults campaign's `pd_sac` arm), fault-free, with each fault kind from 40 s,
# and fault-free with the detector off, interleaved, ROUNDS rounds. Each run's figure is the
# time simulate prints for its run (a trace row every second, no run.mcap).
#
#   scripts/fault-cost.sh [ROUNDS]      (default 7)
#
# Needs target/release/plant-sim (cargo build --release -p campaign). Prints every run and, per
# case, the median and its ratio to the fault-free median.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-7}
BIN=target/release/plant-sim
DIR=$(mktemp -d)
trap 'rm -rf "$DIR"' EXIT
BASE='[estimator]
enabled = true
[actuators]
max_thrust = 1.0
max_voltage = 12.0
latch_valves = true
[fault_detection]
ride = true
'
fault() { printf '%s[faults]\ntime = 40.0\n%s' "$BASE" "$1"; }
printf '%s' "$BASE" >"$DIR/fault_free.toml"
fault $'kind = "thruster_stuck"\naxis = 1\nvalue = 0.6\n' >"$DIR/thruster_stuck.toml"
fault $'kind = "thruster_lost"\naxis = 0\n' >"$DIR/thruster_lost.toml"
fault $'kind = "reel_torque"\naxis = 1\nfraction = 0.6\n' >"$DIR/reel_torque.toml"
fault $'kind = "length_sensor_freeze"\naxis = 2\n' >"$DIR/length_sensor_freeze.toml"
fault $'kind = "reel_jam"\naxis = 0\n' >"$DIR/reel_jam.toml"
printf '[estimator]\nenabled = true\n[actuators]\nmax_thrust = 1.0\nmax_voltage = 12.0\n[fault_detection]\nenabled = false\n' \
    >"$DIR/no_detector.toml"
CASES="fault_free thruster_stuck thruster_lost reel_torque length_sensor_freeze reel_jam no_detector"
for r in $(seq "$ROUNDS"); do
    for k in $CASES; do
        ms=$("$BIN" simulate --scenario "$DIR/$k.toml" --out "$DIR/run-$k" --force --no-mcap \
            --every 1.0 2>&1 | sed -n 's/.* in \([0-9.]*\) ms$/\1/p')
        echo "round $r $k $ms ms"
        echo "$k $ms" >>"$DIR/times"
    done
done
python3 - "$DIR/times" <<'EOF'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    k, ms = line.split()
    runs[k].append(float(ms))
ff = statistics.median(runs["fault_free"])
for k, v in runs.items():
    m = statistics.median(v)
    print(f"{k:22s} median {m:7.1f} ms  {m / ff:.2f}x fault-free")
EOF
