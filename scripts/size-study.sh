#!/usr/bin/env bash
# The size study of issue 19 (item 5): per plant, the return of the best route at each leaf
# budget, so that a user can pick the smallest tree that does the job. Each run is
# `train --env PLANT --max-leaf-nodes L --seed S` with no --algo: the plant's measured best route
# once `train --env ID` picks it (issue 19 item 4, landing on main from another branch; until
# then it runs the plant's DTPO preset), so this script needs no route logic. The figure is the
# deterministic tree over the run's final evaluation (start states it never saw), summary.json's
# mean_return. Not a test. EXTRA_ARGS (default empty) is appended to every `train`, e.g.
# EXTRA_ARGS="--max-iterations 5" for a quick check of the script itself.
#
#   scripts/size-study.sh OUT [SEEDS] [PLANTS] [LEAVES]    e.g. scripts/size-study.sh /tmp/sizes "1 2 3"
#
# Writes OUT/<plant>/leaves<L>/seed<S>/ (a run whose summary.json exists is skipped), prints
# `report OUT --table sizes` and writes OUT/figures/sizes-<plant>.png and .svg.
set -euo pipefail
out=${1:?usage: size-study.sh OUT [SEEDS] [PLANTS] [LEAVES]}
seeds=${2:-1 2 3}
plants=${3:-CartPole-v1 Acrobot-v1 MountainCar-v0 MountainCarContinuous-v0 Pendulum-v1}
leaves=${4:-2 4 8 16 32}
bin=${DTPO_TRAIN:-target/release/dtpo-train}
read -r -a extra <<<"${EXTRA_ARGS:-}"
mkdir -p "$out"
for plant in $plants; do
  for seed in $seeds; do
    for L in $leaves; do
      dir=$out/$plant/leaves$L/seed$seed
      [ -f "$dir/summary.json" ] && continue
      rm -rf "$dir"
      mkdir -p "$(dirname "$dir")"
      "$bin" train --env "$plant" --max-leaf-nodes "$L" --seed "$seed" --out "$dir" --quiet "${extra[@]}" >/dev/null
    done
  done
done
"$bin" report "$out" --table sizes --figures "$out/figures"
