#!/usr/bin/env bash
# The whole match (scripts/match/README.md): every library at every seed, two trainings at a
# time, then the report and its figure.
#   scripts/match/run.sh OUT STEPS "1 2 3" [PYTHON] [BIN_DIR]
# PYTHON (default python3) has ttfs, torch, stable-baselines3, rliable and matplotlib; BIN_DIR
# (default target/release) holds the trainer.
set -euo pipefail
out=${1:?OUT folder}
steps=${2:?env steps per run}
seeds=${3:?seeds, e.g. "1 2 3"}
py=${4:-python3}
bin=${5:-$(cd "$(dirname "$0")/../.." && pwd)/target/release}
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
train() {
    "$py" "$here/match.py" train --lib "$1" --seed "$2" --steps "$steps" --out "$out" --bin-dir "$bin" \
        >"$out/$1-seed-$2.log" 2>&1 && tail -n 1 "$out/$1-seed-$2.log" \
        || { echo "$1 seed $2 failed: see $out/$1-seed-$2.log"; return 1; }
}
# Ours first at the first seed: SB3 and CleanRL take the hyperparameters from its config.toml.
first=${seeds%% *}
train ours "$first" || exit 1
for s in $seeds; do
    for lib in sb3 cleanrl ours; do
        [ "$lib" = ours ] && [ "$s" = "$first" ] && continue
        train "$lib" "$s" || true &
        while [ "$(jobs -rp | wc -l)" -ge 2 ]; do wait -n; done
    done
done
wait
"$py" "$here/match.py" report --out "$out" --figure "$out/match.png"
