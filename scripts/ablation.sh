#!/usr/bin/env bash
# The ablation of `--preset best` (docs/paper.md): each improvement switched off in turn on
# Pendulum-v1, seeds 1-3. The grid is `dtpo-train sweep --study ablation` (one run at a time, so
# that the wall times are comparable), the table `dtpo-train report --table ablation`.
# Restartable: finished runs are kept, interrupted ones resumed.
# Usage: scripts/ablation.sh [OUT_DIR]   (default runs/ablation; SEEDS="1 2 3" or "1-3";
# DTPO_TRAIN=binary to use a built dtpo-train)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/ablation}
seeds=$(echo "${SEEDS:-1-3}" | tr -s ' ' ',')
bin=${DTPO_TRAIN:-target/release/dtpo-train}
[ -n "${DTPO_TRAIN:-}" ] || cargo build -q --release -p dtpo-train
"$bin" sweep --study ablation --seeds "$seeds" --jobs 1 --out "$out"
"$bin" report "$out" --table ablation
