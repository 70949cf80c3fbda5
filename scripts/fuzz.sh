#!/usr/bin/env bash
# A bounded fuzz run of the policy-file decoder (and the controller's load of what it accepts).
#   scripts/fuzz.sh [SECONDS]   (default 60)
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). Seeds the corpus with
# valid policies from `controller policy init` so the fuzzer starts inside the format.
# Exits non-zero if the fuzzer finds a crash (the input is saved under fuzz/artifacts/).
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
corpus=fuzz/corpus/decode_policy
mkdir -p "$corpus"
if [ -z "$(ls -A "$corpus" 2>/dev/null)" ]; then
    cargo build -q -p controller --bin controller
    bin=${CARGO_TARGET_DIR:-target}/debug/controller
    "$bin" policy init --role tether --hidden 8 --seed 1 --out "$corpus/tether-8.pol" >/dev/null
    "$bin" policy init --role satellite --hidden 8,4 --seed 2 --out "$corpus/satellite-8-4.pol" >/dev/null
    "$bin" policy init --role tether --hidden 16,16,16 --seed 3 --activation tanh --out "$corpus/tether-tanh.pol" >/dev/null
fi
# -max_len: room for the small seeds and their mutations; full-size files are exercised by the tests.
cargo +nightly fuzz run decode_policy "$corpus" -- -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048
