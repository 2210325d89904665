#!/usr/bin/env bash
# One SAC update (batch 64, 2 x 512, ieee33 sizes) in Rust (tch, criterion) and the same update in
# PyTorch from Python, one after the other in one run, both on one thread. Prints both medians.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo bench -p sa2co-agent --bench update -- --noplot 2>&1 | grep -E "^(sac_|\s+time:)" | paste - - | sed 's/  */ /g'
echo "PyTorch $(python3 -c 'import torch; print(torch.__version__)'), same update:"
python3 scripts/sac_update.py 1
