#!/usr/bin/env bash
# SAC updates per second, ours (candle, `trainer bench`) against PyTorch doing the same update
# (scripts/bench_pytorch_sac.py), interleaved on one pinned core, ROUNDS rounds per level.
#
#   scripts/bench-vs-pytorch.sh [ROUNDS] [UPDATES]      (defaults 3 and 1000)
#
# Needs target/release/trainer (cargo build --release -p trainer) and a Python with torch:
# PYTHON=/path/to/python (default: python3). PyTorch is not a dependency of the workspace or of
# CI; one way to get it: python3 -m venv /tmp/torch && /tmp/torch/bin/pip install torch
# --index-url https://download.pytorch.org/whl/cpu, then PYTHON=/tmp/torch/bin/python.
# CORE picks the core (default 1). Prints each pair and the median ratio per level.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-3}
UPDATES=${2:-1000}
PY=${PYTHON:-python3}
CORE=${CORE:-1}
BIN=target/release/trainer
[ -x "$BIN" ] || { echo "no $BIN: run cargo build --release -p trainer first" >&2; exit 2; }
"$PY" -c "import torch" 2>/dev/null || {
    echo "$PY has no torch: set PYTHON to a Python with torch (see the header of $0)" >&2
    exit 2
}
export RAYON_NUM_THREADS=1
for level in tether satellite; do
    if [ "$level" = tether ]; then dims="--obs 18 --act 3"; else dims="--obs 36 --act 6"; fi
    extra=()
    [ "$level" = satellite ] && extra=(--tether-policy policies/tether.policy)
    ratios=()
    for r in $(seq "$ROUNDS"); do
        ours=$(taskset -c "$CORE" "$BIN" bench --level "$level" --hidden 64,64 \
            --updates "$UPDATES" "${extra[@]}" 2>/dev/null |
            grep -o '[0-9.]* SAC updates/s' | cut -d' ' -f1)
        # shellcheck disable=SC2086
        theirs=$(taskset -c "$CORE" "$PY" -W ignore scripts/bench_pytorch_sac.py $dims --hidden 64,64 \
            --updates "$UPDATES")
        ratio=$(python3 -c "print(f'{$ours / $theirs:.2f}')")
        ratios+=("$ratio")
        echo "$level round $r: ours $ours updates/s, PyTorch $theirs updates/s, ratio $ratio"
    done
    med=$(printf '%s\n' "${ratios[@]}" | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
    echo "$level: median ratio ours/PyTorch $med over $ROUNDS rounds"
done
