#!/usr/bin/env bash
# Runs each cargo-fuzz target (fuzz/fuzz_targets/) for a bounded time, seeded with the shipped
# files, and prints libFuzzer's execution counts. Not part of the test suite.
#   scripts/fuzz.sh [SECONDS_PER_TARGET=60] [TARGET...]
# RUNS=N stops a target after N executions instead (the time bound still holds); SANITIZER=none
# builds without AddressSanitizer (the parsers are safe Rust: what is hunted is a panic, an
# overflow or a hang, and the targets run several times faster).
# A crash is written to fuzz/artifacts/<target>/; reproduce it with
#   cd fuzz && cargo +nightly fuzz run <target> artifacts/<target>/<file>
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(matpower scenario timeseries messages)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
mkdir -p fuzz/corpus/{matpower,scenario,timeseries,messages} fuzz/logs
cp data/networks/*.m fuzz/corpus/matpower/
cp scenarios/*.toml fuzz/corpus/scenario/
head -200 data/gb_2019_2020_hourly.csv > fuzz/corpus/timeseries/head.csv
printf '\0%.0s' $(seq 200) > fuzz/corpus/messages/zeros
cd fuzz
for t in "${targets[@]}"; do
    echo "== $t: ${secs} s"
    # -timeout: a single input taking over 10 s is reported as a hang.
    cargo +nightly fuzz run --sanitizer "${SANITIZER:-address}" "$t" "corpus/$t" -- -max_total_time="$secs" ${RUNS:+-runs="$RUNS"} -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 >"logs/$t.log" 2>&1 || {
        echo "$t: FAILED (see fuzz/logs/$t.log and fuzz/artifacts/$t/)"
        tail -30 "logs/$t.log"
        continue
    }
    grep -E "stat::number_of_executed_units|stat::peak_rss_mb|Done [0-9]+ runs" "logs/$t.log" | tr '\n' ' '
    echo
done
