#!/usr/bin/env bash
# The whole test suite, from a fresh clone: installs what the build needs, then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo test --workspace --release "$@"
# The Python package's tests (python/tests), against the wheel env.sh installed. They start
# co-simulated runs with target/release/sa2co, which the Rust suite above has built.
cargo build --release --quiet --workspace --bins
root="$(pwd)"
rc=0
(cd / && SA2CO_BIN="$root/target/release" python3 -m pytest -q -p no:cacheprovider "$root/python/tests") || rc=$?
# pytest's exit 5 is "no tests collected": a suite that ran nothing has failed too.
[ "$rc" -eq 0 ] || { echo "python tests: pytest exited $rc" >&2; exit "$rc"; }
