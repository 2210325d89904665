#!/usr/bin/env bash
# One SAC update (batch 64, 2 x 512, ieee33 sizes) in Rust (tch, criterion) and the same update in
# PyTorch from Python, one after the other in one run, both on one thread. Prints both medians,
# wall clock and the thread's CPU time (the machine may be shared: CPU time leaves other jobs out).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
cargo bench -p sa2co-learn --bench update -- --noplot 2>&1 | grep -E "^(sac_|\s+time:)" | sed -E "s/\s+time:/ time:/" | awk "/time:/{print prev \$0; prev=\"\"; next} {prev=\$0}"
echo "PyTorch $(python3 -c 'import torch; print(torch.__version__)' 2>/dev/null), same update:"
python3 -W ignore scripts/sac_update.py 1 2>&1 | grep -v "_conversion_method_template\|Failed to initialize NumPy"
