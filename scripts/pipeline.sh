#!/usr/bin/env bash
# The main job, end to end, on the embedded default:
#   train a 32-leaf DTPO-c tree on fixed-point (Q15.16) observations,
#   then refine its thresholds and leaves (Pendulum-v1's route)        →  tree.json
#   compile it to no_std Rust (f32 and integer-only)                    →  policy.rs
#   build the freestanding firmware with that policy, twice (f32, fixed point)
#   fly it in the simulated hardware-in-the-loop rig and check every episode's return against
#   `dtpo-train eval` bit for bit.
# Usage: scripts/pipeline.sh [OUT_DIR]   (default runs/pipeline; SEED=3 by default;
#        OBS_ENCODING=f32 trains on raw f32 observations and flies only the f32 policy)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/pipeline}
seed=${SEED:-3}
episodes=${EPISODES:-100}
obs_encoding=${OBS_ENCODING:-fixed:16}
case "$obs_encoding" in
  f32) variants=f32 ;;
  fixed:*) variants="f32 fixed" ;;
  *) echo "pipeline.sh: OBS_ENCODING must be f32 or fixed:<bits>, not '$obs_encoding'" >&2; exit 2 ;;
esac
case "$out" in /*) out_abs=$out ;; *) out_abs=$PWD/$out ;; esac

echo "==> building dtpo-train and dtpo-codegen"
cargo build -q --release -p dtpo-train -p dtpo-codegen

if [ -f "$out/summary.json" ]; then
  echo "==> $out holds a finished run; using its tree.json (delete the directory to train again)"
elif [ -f "$out/checkpoint.bin" ]; then
  echo "==> continuing the run in $out"
  target/release/dtpo-train train --resume "$out"
else
  echo "==> training (Pendulum-v1's route: DTPO-c, best preset, 32 leaves, then refinement; $obs_encoding observations, seed $seed) into $out"
  target/release/dtpo-train train --obs-encoding "$obs_encoding" --seed "$seed" --out "$out"
fi

echo "==> generating $out/policy.rs"
target/release/dtpo-codegen "$out/tree.json" -o "$out/policy.rs"
grep -c "if obs" "$out/policy.rs" | sed 's/^/    comparisons in the generated functions: /'

for variant in $variants; do
  features=freestanding
  [ "$variant" = fixed ] && features=freestanding,fixed-policy
  echo "==> building the freestanding firmware ($variant policy)"
  DTPO_POLICY="$out_abs/policy.rs" cargo build -q -p firmware-example --profile firmware \
    --features "$features" --target-dir "target/pipeline-$variant"
  bin="target/pipeline-$variant/firmware/firmware"
  size -A "$bin" | awk '$1 == ".text" {print "    .text bytes: " $2}'
  echo "==> flying $episodes episodes through the firmware's byte stream ($variant)"
  target/release/dtpo-train fly --firmware "$bin" --tree "$out/tree.json" --episodes "$episodes"
done
echo "==> done: $out/tree.json, $out/policy.rs"
