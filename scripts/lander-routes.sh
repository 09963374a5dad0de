#!/usr/bin/env bash
# LunarLander by distillation through the gymnasium bridge (docs/results.md, "LunarLander by
# distillation (issue 19)" and "Zoo teachers (issue 19)"). Per plant and seed: the teacher
# (`train --algo ppo`, which runs the SB3 zoo's PPO preset on both landers: the teacher `train
# --algo viper` trains first in DIR/teacher, run here on its own so that its seconds are its
# own; the first table's continuous rows had `--algo rpo --total-timesteps 1000000`, TEACHER
# below), then the 32-leaf distillation
# of it (`train --algo viper --teacher`), then, with POLISH=B, the tree refined (`polish
# --thresholds --budget B --episodes ${POLISH_EPISODES:-50}`). Every figure is the deterministic
# policy over the 1000 held-out episodes of the seed (the run's final evaluation, the start states
# of `eval --seed S --episodes 1000`): mean return and the share of episodes ≥ 200. Not a test;
# needs a Python with gymnasium and Box2D (scripts/gym-bridge.sh). Restartable: a finished step
# is skipped.
#
#   scripts/lander-routes.sh OUT [SEEDS] [PLANTS]    e.g. scripts/lander-routes.sh /tmp/lander "1 2 3"
#
# TEACHER="--algo rpo --total-timesteps 1000000" (say) trains every plant's teacher with those
# flags instead.
#
# Writes OUT/<plant>/{teacher,viper}-s<S>/ and appends one line per figure to OUT/results.tsv:
# plant, route, seed, leaves, mean return, share ≥ 200, wall seconds, and `uptime`'s 1-minute
# load average when the step ended.
set -euo pipefail
out=${1:?usage: lander-routes.sh OUT [SEEDS] [PLANTS]}
seeds=${2:-1 2 3}
plants=${3:-gym:LunarLander-v3 gym:LunarLanderContinuous-v3}
bin=${DTPO_TRAIN:-target/release/dtpo-train}
leaves=${LEAVES:-32}
mkdir -p "$out"
score() { # returns.json (a summary.json or an `eval` output) -> "mean<TAB>share>=200"
  python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); r=d["returns"]
print("%.1f\t%.1f" % (d["mean_return"], 100 * sum(x >= 200 for x in r) / len(r)))' "$1"
}
record() { # plant route seed leaves returns.json seconds
  local load; load=$(cut -d' ' -f1 /proc/loadavg)
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$4" "$(score "$5")" "$6" "$load" | tee -a "$out/results.tsv"
}
timed() { # dir command...: runs the command, prints its wall seconds
  local t0; t0=$(date +%s.%N)
  "${@:2}" --out "$1" --quiet >/dev/null
  python3 -c "import time; print(round(time.time() - $t0, 1))"
}
for plant in $plants; do
  case ${TEACHER:+set}:$plant in
    set:*) read -r -a teacher <<<"$TEACHER" ;;
    *) teacher=(--algo ppo) ;;
  esac
  dir=$out/${plant#gym:}
  mkdir -p "$dir"
  for seed in $seeds; do
    t=$dir/teacher-s$seed
    if [ ! -f "$t/summary.json" ]; then
      rm -rf "$t"
      secs=$(timed "$t" "$bin" train --env "$plant" "${teacher[@]}" --eval-interval 10 --evaluation-rollouts 1000 --seed "$seed")
      record "$plant" "teacher ${teacher[1]}" "$seed" - "$t/summary.json" "$secs"
    fi
    v=$dir/viper-s$seed
    if [ ! -f "$v/summary.json" ]; then
      rm -rf "$v"
      secs=$(timed "$v" "$bin" train --env "$plant" --algo viper --max-leaf-nodes "$leaves" --seed "$seed" --teacher "$t")
      record "$plant" viper "$seed" "$leaves" "$v/summary.json" "$secs"
    fi
    if [ -n "${POLISH:-}" ] && [ ! -f "$v/refined-b$POLISH.eval.json" ]; then
      t0=$(date +%s.%N)
      "$bin" polish "$v/tree.json" --out "$v/refined-b$POLISH.json" --thresholds --budget "$POLISH" \
        --episodes "${POLISH_EPISODES:-50}" --seed "$seed" >/dev/null
      secs=$(python3 -c "import time; print(round(time.time() - $t0, 1))")
      "$bin" eval "$v/refined-b$POLISH.json" --seed "$seed" --episodes 1000 --per-episode >"$v/refined-b$POLISH.eval.json"
      record "$plant" "viper+refine$POLISH" "$seed" "$leaves" "$v/refined-b$POLISH.eval.json" "$secs"
    fi
  done
done
