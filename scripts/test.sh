#!/usr/bin/env bash
# The whole test suite, from a fresh clone: installs what the build needs, then runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/python.sh
# The binaries first, with every feature: the end-to-end tests and the Python tests run these
# (SA2CO_BIN), so the workspace is built once.
source scripts/build.sh -- train hosts
export SA2CO_BIN="$(pwd)/target/release"
cargo test --workspace --release --features train,hosts "$@"
# The Python package's tests (python/tests), against the wheel python.sh installed.
root="$(pwd)"
rc=0
(cd / && python3 -m pytest -q -p no:cacheprovider "$root/python/tests") || rc=$?
# pytest's exit 5 is "no tests collected": a suite that ran nothing has failed too.
[ "$rc" -eq 0 ] || { echo "python tests: pytest exited $rc" >&2; exit "$rc"; }
