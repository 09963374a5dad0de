#!/usr/bin/env bash
# The gymnasium bridge's results (docs/results.md, "Through the gymnasium bridge"):
# `dtpo-train sweep --study gym-bridge` (LunarLander-v3 with DTPO and LunarLanderContinuous-v3
# with DTPO-c on their bridged presets, CartPole-v1 native and through the bridge, seeds 1-3;
# CleanRL's PPO/RPO through the bridge on seed 1), one run at a time under `nice`, restartable;
# then the throughput bench and one table row per run (`dtpo-train report --table bridge`).
# Needs a Python with gymnasium and Box2D:
#   python3 -m pip install gymnasium==1.4.0 box2d==2.3.10 pygame==2.6.1
# Usage: scripts/gym-bridge.sh [OUT=runs/gym]   (B=path/to/dtpo-train to use a built binary)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/gym}
if [ -z "${B:-}" ]; then
  cargo build --release -p dtpo-train
  B=target/release/dtpo-train
fi
nice -n 10 "$B" sweep --study gym-bridge --seeds 1-3 --jobs 1 --out "$OUT"
for env in gym:CartPole-v1 gym:LunarLander-v3; do
  for n in 1 16 64; do nice -n 10 "$B" bench-bridge --env "$env" --envs "$n" --steps 100000 --repeat 5; done
done | tee "$OUT/bench.jsonl"
"$B" report "$OUT" --table bridge
