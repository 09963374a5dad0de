#!/usr/bin/env bash
# The gymnasium bridge's results (docs/results.md, "Through the gymnasium bridge"): LunarLander-v3
# (DTPO) and LunarLanderContinuous-v3 (DTPO-c) with their bridged preset, seeds 1-3; CartPole-v1
# native and through the bridge (the same preset), seeds 1-3; CleanRL PPO/RPO through the bridge;
# the throughput bench. One run at a time (`nice`), each skipped when its summary.json exists, so
# the script can be re-run after an interruption. Needs a Python with gymnasium and Box2D:
#   python3 -m pip install gymnasium==1.4.0 box2d==2.3.10 pygame==2.6.1
# Usage: scripts/gym-bridge.sh [OUT=runs/gym]   (B=path/to/dtpo-train to use a built binary)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/gym}
if [ -z "${B:-}" ]; then
  cargo build --release -p dtpo-train
  B=target/release/dtpo-train
fi
run() { # DIR ARGS...
  local dir=$1; shift
  if [ -f "$dir/summary.json" ]; then return; fi
  if [ -f "$dir/checkpoint.bin" ] || [ -f "$dir/rpo-checkpoint.bin" ]; then
    nice -n 10 "$B" train --resume "$dir" --quiet "${@: -2}"   # RPO/PPO: --eval-interval again
  else
    nice -n 10 "$B" train --out "$dir" --quiet "$@"
  fi
}
for s in 1 2 3; do run "$OUT/LunarLander-v3/dtpo/seed$s" --env gym:LunarLander-v3 --seed "$s"; done
for s in 1 2 3; do run "$OUT/LunarLanderContinuous-v3/dtpo-c/seed$s" --env gym:LunarLanderContinuous-v3 --seed "$s"; done
for s in 1 2 3; do
  run "$OUT/CartPole-v1/native/seed$s" --env CartPole-v1 --seed "$s"
  run "$OUT/CartPole-v1/bridge/seed$s" --env gym:CartPole-v1 --seed "$s"
done
# CleanRL's scripts through the same bridge, evaluated every 10 iterations (50 lander episodes
# after every iteration would cost far more than the training): ppo.py's defaults (500 k steps,
# 4 environments) on the discrete lander; 1 M steps of ppo_continuous_action.py and
# rpo_continuous_action.py on the continuous one (RPO's own 8 M would take hours through the bridge).
run "$OUT/LunarLander-v3/ppo/seed1" --env gym:LunarLander-v3 --algo ppo --seed 1 --eval-interval 10
run "$OUT/LunarLanderContinuous-v3/ppo/seed1" --env gym:LunarLanderContinuous-v3 --algo ppo --seed 1 --total-timesteps 1000000 --eval-interval 10
run "$OUT/LunarLanderContinuous-v3/rpo/seed1" --env gym:LunarLanderContinuous-v3 --algo rpo --seed 1 --total-timesteps 1000000 --eval-interval 10
for env in gym:CartPole-v1 gym:LunarLander-v3; do
  for n in 1 16 64; do nice -n 10 "$B" bench-bridge --env "$env" --envs "$n" --steps 100000 --repeat 5; done
done | tee "$OUT/bench.jsonl"
# One line per run: env, algorithm, seed, final 1000-episode return, wall seconds.
for f in "$OUT"/*/*/seed*/summary.json; do
  python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(sys.argv[1], round(d.get("mean_return", d.get("eval_mean", float("nan"))), 1), round(d.get("wall_seconds", d.get("train_seconds", 0)), 1))' "$f"
done
