#!/usr/bin/env bash
# The lanes figures of docs/measurements.md ("Campaigns and lanes"), side by side in one run:
#   1. the per-core cost of one paired campaign sample against one whole-process
#      `plant-sim simulate --pd-only`: `campaign run --jobs 1` pinned to one core (taskset) on
#      200 samples of campaigns/dispersed.toml (its shard 0/5), wall time per sample, against
#      the median wall time of seven pinned `simulate --pd-only` runs; with --lanes 1 (one
#      sample at a time) and with the default lanes;
#   2. samples/s with --jobs 2 against --jobs 1 (the same 200 samples, unpinned);
#   3. trainer env steps/s with one environment and with eight (`trainer bench --envs`).
# Usage: scripts/lanes-figures.sh [CPU]   (CPU to pin to, default 1). Builds in release first.
set -euo pipefail
cd "$(dirname "$0")/.."
cpu=${1:-1}
cargo build --release -q -p campaign -p trainer --bins
bin=target/release/plant-sim
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

now() { date +%s.%N; }
wall() { # wall seconds of "$@"
    local t0 t1
    t0=$(now)
    "$@" >/dev/null 2>&1
    t1=$(now)
    echo "$t1 - $t0" | bc -l
}

sims=()
for i in 1 2 3 4 5 6 7; do
    sims+=("$(wall taskset -c "$cpu" "$bin" simulate --pd-only --force --out "$tmp/sim")")
done
sim=$(printf '%s\n' "${sims[@]}" | sort -g | sed -n 4p)

campaign() { # lanes jobs [pin]: wall seconds; a failed run stops the script
    local pin=() out="$tmp/c-$1-$2${3:+-$3}" t
    [ -n "${3:-}" ] && pin=(taskset -c "$cpu")
    t=$(wall "${pin[@]}" "$bin" campaign run --quiet --spec campaigns/dispersed.toml --shard 0/5 \
        --lanes "$1" --jobs "$2" --out "$out")
    [ -s "$out/samples.jsonl" ] || { echo "campaign --lanes $1 --jobs $2 wrote no samples" >&2; exit 1; }
    echo "$t"
}
one=$(campaign 1 1 pin)
lanes=$(campaign 8 1 pin)
cmp -s "$tmp/c-1-1-pin/samples.jsonl" "$tmp/c-8-1-pin/samples.jsonl" \
    || { echo "samples.jsonl differs between --lanes 1 and --lanes 8" >&2; exit 1; }
j1=$(campaign 8 1)
j2=$(campaign 8 2)

printf 'simulate --pd-only, median of 7 pinned: %.4f s\n' "$sim"
printf 'campaign --jobs 1 pinned, 200 samples x 5 arms, --lanes 1: %.2f s = %.4f s per sample = %.2fx simulate\n' \
    "$one" "$(echo "$one / 200" | bc -l)" "$(echo "$one / 200 / $sim" | bc -l)"
printf 'campaign --jobs 1 pinned, 200 samples x 5 arms, --lanes 8: %.2f s = %.4f s per sample = %.2fx simulate\n' \
    "$lanes" "$(echo "$lanes / 200" | bc -l)" "$(echo "$lanes / 200 / $sim" | bc -l)"
printf 'campaign --lanes 8: --jobs 1 %.1f samples/s, --jobs 2 %.1f samples/s: %.2fx\n' \
    "$(echo "200 / $j1" | bc -l)" "$(echo "200 / $j2" | bc -l)" "$(echo "$j1 / $j2" | bc -l)"
for k in 1 8; do
    taskset -c "$cpu" target/release/trainer bench --updates 100 --envs "$k" | sed "s/^/trainer bench --envs $k: /"
done
