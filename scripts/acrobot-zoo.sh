#!/usr/bin/env bash
# Acrobot-v1 with the SB3 zoo's PPO as the teacher (docs/results.md, "Acrobot-v1 with the zoo's
# PPO teacher"). Per seed: the teacher (`train --algo ppo --teacher-preset zoo`: VecNormalize
# shared by 16 environments of 256 steps, 1 M steps; on its own so its seconds are its own),
# the 16-leaf distillation of it (`train --algo viper --teacher`), then the tree refined
# (`polish --thresholds --budget ${BUDGET:-4000}`): the `viper+refine` route of the table with
# this teacher. Every figure is the deterministic policy over the 1000 held-out episodes of the
# seed (`eval --seed S --episodes 1000`; the teacher's own final evaluation, the same start
# states). Not a test. Restartable: a finished step is skipped.
#
#   scripts/acrobot-zoo.sh OUT [SEEDS]    e.g. scripts/acrobot-zoo.sh /tmp/acrobot "1 2 3 4 5"
#
# Appends one line per figure to OUT/results.tsv: plant, stage, seed, leaves, mean return, wall
# seconds, and the 1-minute load average when the step ended.
set -euo pipefail
out=${1:?usage: acrobot-zoo.sh OUT [SEEDS]}
seeds=${2:-1 2 3 4 5}
bin=${DTPO_TRAIN:-target/release/dtpo-train}
budget=${BUDGET:-4000}
plant=Acrobot-v1
leaves=16
mkdir -p "$out"
secs_since() { python3 -c "import time; print(round(time.time() - $1, 1))"; }
line() { # stage seed leaves mean seconds
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$plant" "$1" "$2" "$3" "$4" "$5" "$(cut -d' ' -f1 /proc/loadavg)" |
    tee -a "$out/results.tsv"
}
mean_of() { python3 -c 'import json,sys; print(round(json.load(open(sys.argv[1]))["mean_return"], 2))' "$1"; }
tree_mean() { "$bin" eval "$1" --seed "$2" --episodes 1000 | python3 -c 'import json,sys; print(round(json.load(sys.stdin)["mean_return"], 2))'; }
for seed in $seeds; do
  t=$out/teacher-s$seed
  if [ ! -f "$t/summary.json" ]; then
    rm -rf "$t"
    t0=$(date +%s.%N)
    "$bin" train --env $plant --algo ppo --teacher-preset zoo --eval-interval 10 --evaluation-rollouts 1000 \
      --seed "$seed" --out "$t" --quiet >/dev/null
    line "teacher ppo zoo" "$seed" - "$(mean_of "$t/summary.json")" "$(secs_since "$t0")"
  fi
  v=$out/viper-s$seed
  if [ ! -f "$v/summary.json" ]; then
    rm -rf "$v"
    t0=$(date +%s.%N)
    "$bin" train --env $plant --algo viper --max-leaf-nodes $leaves --seed "$seed" --teacher "$t" \
      --out "$v" --quiet >/dev/null
    line viper "$seed" $leaves "$(tree_mean "$v/tree.json" "$seed")" "$(secs_since "$t0")"
  fi
  refined=$v/refined-b$budget.json
  if [ ! -f "$refined" ]; then
    t0=$(date +%s.%N)
    "$bin" polish "$v/tree.json" --out "$refined" --thresholds --budget "$budget" --seed "$seed" >/dev/null
    line "viper+refine$budget" "$seed" $leaves "$(tree_mean "$refined" "$seed")" "$(secs_since "$t0")"
  fi
done
