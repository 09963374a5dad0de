#!/usr/bin/env bash
# The routes of issue 19 on the native classic-control plants: distillation (`train --algo
# viper`, a PPO teacher trained first in the same command), the distilled tree refined
# (`polish --thresholds`), and DTPO's own tree (`train --route dtpo`, the plant's preset) refined
# the same way (`train --route dtpo+refine` and `viper+refine` chain the same two steps in one
# command, which `train` with no route flag does on these plants). Every figure is the deterministic tree over the 1000 held-out episodes of the seed
# (`eval --seed S --episodes 1000`), which no route's selection sees. Not a test. BUDGET
# (default 4000, polish's) caps the trees a refinement evaluates; ROUTES picks viper and/or dtpo.
#
#   scripts/routes.sh OUT [SEEDS] [PLANTS]    e.g. scripts/routes.sh /tmp/routes "1 2 3"
#
# Writes OUT/<plant>/<route>/seed<S>/ and appends one line per figure to OUT/results.tsv.
set -euo pipefail
out=${1:?usage: routes.sh OUT [SEEDS] [PLANTS]}
seeds=${2:-1 2 3}
plants=${3:-CartPole-v1 Acrobot-v1 MountainCar-v0 MountainCarContinuous-v0 Pendulum-v1}
routes=${ROUTES:-viper dtpo}
budget=${BUDGET:-4000}
bin=${DTPO_TRAIN:-target/release/dtpo-train}
leaves() {
  case $1 in
    CartPole-v1) echo 4 ;; Acrobot-v1) echo 16 ;; MountainCar-v0) echo 8 ;;
    MountainCarContinuous-v0) echo 16 ;; Pendulum-v1) echo 32 ;; *) echo 16 ;;
  esac
}
mkdir -p "$out"
record() { # plant route seed tree seconds
  local r
  r=$("$bin" eval "$4" --seed "$3" --episodes 1000 | python3 -c 'import json,sys; print(json.load(sys.stdin)["mean_return"])')
  printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$(leaves "$1")" "$r" "$5" | tee -a "$out/results.tsv"
}
for plant in $plants; do
  n=$(leaves "$plant")
  for seed in $seeds; do
    for route in $routes; do
      dir=$out/$plant/$route/seed$seed
      if [ ! -f "$dir/summary.json" ]; then
        rm -rf "$dir"
        mkdir -p "$(dirname "$dir")"
        t0=$(date +%s.%N)
        if [ "$route" = viper ]; then
          "$bin" train --env "$plant" --algo viper --max-leaf-nodes "$n" --seed "$seed" --out "$dir" --quiet >/dev/null
        else
          "$bin" train --env "$plant" --route dtpo --max-leaf-nodes "$n" --seed "$seed" --out "$dir" --quiet >/dev/null
        fi
        secs=$(python3 -c "import time; print(round(time.time() - $t0, 1))")
        record "$plant" "$route" "$seed" "$dir/tree.json" "$secs"
      fi
      refined=$dir/refined-b$budget.json
      if [ ! -f "$refined" ]; then
        t0=$(date +%s.%N)
        "$bin" polish "$dir/tree.json" --out "$refined" --thresholds --budget "$budget" --seed "$seed" >/dev/null
        secs=$(python3 -c "import time; print(round(time.time() - $t0, 1))")
        record "$plant" "$route+refine$budget" "$seed" "$refined" "$secs"
      fi
    done
  done
done
