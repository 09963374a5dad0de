#!/usr/bin/env bash
# The per-plant results of docs/results.md: every registered plant, seeds 1-5 by default, each
# with its own best preset, and CleanRL's PPO (and RPO on a box) beside it, 1000 held-out
# episodes per run (`dtpo-train sweep --study classic-control`); then the markdown table
# (`dtpo-train report --table classic-control`). Restartable: finished runs are kept.
# Usage: scripts/classic-control.sh [OUT_DIR] [SEEDS]   (default runs/classic-control 1-5)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/classic-control}
seeds=${2:-1-5}
cargo build -q --release -p dtpo-train
target/release/dtpo-train sweep --study classic-control --seeds "$seeds" --out "$out"
target/release/dtpo-train report "$out" --table classic-control
