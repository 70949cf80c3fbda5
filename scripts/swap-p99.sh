#!/usr/bin/env bash
# Does a policy swap change the controller's compute time? (target: under 10 % on the p99)
#   scripts/swap-p99.sh [PAIRS] [SECONDS]     (defaults 3 pairs of 30 s)
# Runs PAIRS realtime SIL runs without a swap and PAIRS with a swap every 5 s (alternating two
# 256-256 satellite policies, so every swap brings cold weights), interleaved so that both see
# the same machine, and prints each run's compute p99 and the median ratio swap / no-swap.
# Uses the release binaries in target/release (build them with the README's first command).
# Needs python3 (to read timing.json).
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${1:-3}
secs=${2:-30}
bin=${CARGO_TARGET_DIR:-target}/release
out=$(mktemp -d /tmp/swap-p99.XXXXXX)
"$bin/controller" policy init --role satellite --hidden 256,256 --seed 11 --out "$out/a.policy" >/dev/null
"$bin/controller" policy init --role satellite --hidden 256,256 --seed 12 --out "$out/b.policy" >/dev/null
swaps=()
k=0
for ((t = 5; t < secs; t += 5)); do
    if ((k % 2 == 0)); then f=b; else f=a; fi
    swaps+=(--swap "$t:$out/$f.policy")
    k=$((k + 1))
done
common=(--mode realtime --duration "$secs" --satellite-policy "$out/a.policy" --quiet)
for ((i = 1; i <= pairs; i++)); do
    "$bin/sil" run "${common[@]}" --out "$out/plain-$i"
    "$bin/sil" run "${common[@]}" "${swaps[@]}" --out "$out/swap-$i"
done
python3 - "$out" "$pairs" <<'PY'
import json, statistics, sys
out, pairs = sys.argv[1], int(sys.argv[2])
def p(kind, i):
    t = json.load(open(f"{out}/{kind}-{i}/timing.json"))["compute_us"]
    return t["p50"], t["p99"]
def swaps(i):
    s = json.load(open(f"{out}/swap-{i}/summary.json"))["policy_swaps"]
    return sum(1 for x in s if x["outcome"] == "accepted"), len(s)
ratios = []
for i in range(1, pairs + 1):
    (a50, a99), (b50, b99) = p("plain", i), p("swap", i)
    acc, n = swaps(i)
    ratios.append(b99 / a99)
    print(f"pair {i}: compute p50 {a50:.2f} -> {b50:.2f} us, p99 {a99:.2f} -> {b99:.2f} us "
          f"(x{b99 / a99:.3f}), swaps accepted {acc}/{n}")
print(f"median p99 ratio swap / no-swap: {statistics.median(ratios):.3f} over {pairs} pairs ({out})")
PY
