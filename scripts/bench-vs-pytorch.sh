#!/usr/bin/env bash
# SAC updates per second, ours (candle, `trainer bench`) against PyTorch doing the same update
# (scripts/bench_pytorch_sac.py), interleaved, ROUNDS rounds per level and network size. Each
# round runs, one after the other: ours on one thread and PyTorch on one thread, both pinned
# to core CORE, then ours with `--threads 2` pinned to cores CORES.
#
#   scripts/bench-vs-pytorch.sh [ROUNDS] [UPDATES]      (defaults 3 and 500)
#
# HIDDEN lists the sizes (default "64,64 256,256"). Needs target/release/trainer (cargo build
# --release -p trainer) and a Python with torch: PYTHON=/path/to/python (default: python3).
# PyTorch is not a dependency of the workspace or of CI; one way to get it:
# python3 -m venv /tmp/torch && /tmp/torch/bin/pip install torch, then PYTHON=/tmp/torch/bin/python.
# CORE (default 1) and CORES (default 0,1) pick the cores. RT=1 runs every measured process
# under SCHED_FIFO priority 10 (`chrt -f 10`, needs root): on a machine that other work keeps
# busy, each run then has its cores as on a quiet one (the other work waits meanwhile).
# Prints each round and, per level and size, the median of ours/PyTorch on one thread and of
# ours on two threads / ours on one.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-3}
UPDATES=${2:-500}
PY=${PYTHON:-python3}
CORE=${CORE:-1}
CORES=${CORES:-0,1}
HIDDEN=${HIDDEN:-"64,64 256,256"}
PRIO=()
[ "${RT:-0}" = 1 ] && PRIO=(chrt -f 10)
BIN=target/release/trainer
[ -x "$BIN" ] || { echo "no $BIN: run cargo build --release -p trainer first" >&2; exit 2; }
"$PY" -c "import torch" 2>/dev/null || {
    echo "$PY has no torch: set PYTHON to a Python with torch (see the header of $0)" >&2
    exit 2
}
echo "${PRIO[*]:-normal priority}; PyTorch $("$PY" -W ignore -c 'import torch; print(torch.__version__)' 2>/dev/null), $(lscpu | sed -n 's/^Model name: *//p'), load $(cut -d' ' -f1-3 /proc/loadavg)"
ours() { # CPUS THREADS LEVEL HIDDEN
    local extra=()
    [ "$3" = satellite ] && extra=(--tether-policy policies/tether.policy)
    "${PRIO[@]}" taskset -c "$1" "$BIN" bench --level "$3" --hidden "$4" --updates "$UPDATES" \
        --threads "$2" "${extra[@]}" 2>/dev/null | grep -o '[0-9.]* SAC updates/s' | cut -d' ' -f1
}
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
for level in tether satellite; do
    if [ "$level" = tether ]; then dims="--obs 18 --act 3"; else dims="--obs 36 --act 6"; fi
    for hidden in $HIDDEN; do
        vs=()
        two=()
        for r in $(seq "$ROUNDS"); do
            one_t=$(ours "$CORE" 1 "$level" "$hidden")
            # shellcheck disable=SC2086
            torch=$("${PRIO[@]}" taskset -c "$CORE" "$PY" -W ignore scripts/bench_pytorch_sac.py $dims \
                --hidden "$hidden" --updates "$UPDATES")
            two_t=$(ours "$CORES" 2 "$level" "$hidden")
            v=$(python3 -c "print(f'{$one_t / $torch:.2f}')")
            t=$(python3 -c "print(f'{$two_t / $one_t:.2f}')")
            vs+=("$v")
            two+=("$t")
            echo "$level $hidden round $r: ours $one_t updates/s, PyTorch $torch/s (ours/PyTorch $v); ours on 2 threads $two_t/s (${t}x ours on 1)"
        done
        echo "$level $hidden: median ours/PyTorch $(printf '%s\n' "${vs[@]}" | median), median 2 threads / 1 thread $(printf '%s\n' "${two[@]}" | median) over $ROUNDS rounds"
    done
done
echo "load at the end $(cut -d' ' -f1-3 /proc/loadavg)"
