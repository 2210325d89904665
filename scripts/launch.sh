#!/usr/bin/env bash
# The co-simulation's launch script: builds the process binaries on first use (through
# scripts/sa2co) and starts `sa2co run` with the given arguments, e.g.
#   scripts/launch.sh --scenario scenarios/ieee33.toml --agent rule --cores sim=0,agent=0,guard=0,solver=1
# It execs the launcher, so Ctrl-C reaches it: the run stops in order and prints its summary.
set -euo pipefail
exec "$(dirname "$0")/sa2co" run "$@"
