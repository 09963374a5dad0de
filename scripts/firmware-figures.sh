#!/usr/bin/env bash
# Prints the firmware's embedded cost figures: .text size of each build, the policy's share of it
# (the delta against the same firmware built with a 3-split policy that reads every observation), instructions per control
# step (callgrind, replaying recorded sensor frames), and closed-loop steps per second.
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cargo build -q --release -p dtpo-train -p dtpo-codegen

# A minimal policy with the same interface that still reads every observation (so that the
# observation code stays live in the baseline), for the size delta: three splits, four leaves.
# (scripts/baseline-policy.tree.json, shared with scripts/cortex-m.sh sizes)
target/release/dtpo-codegen scripts/baseline-policy.tree.json -o "$work/one-leaf.rs"

text() { size -A "$1" | awk '$1 == ".text" {print $2}'; }
rodata() { size -A "$1" | awk '$1 == ".rodata" {print $2}'; }
build() { # variant policy-file target-dir
  local features=freestanding
  [ "$1" = fixed ] && features=freestanding,fixed-policy
  DTPO_POLICY="$2" cargo build -q -p firmware-example --profile firmware --features "$features" --target-dir "$3"
  echo "$3/firmware/firmware"
}

# Recorded frames: 10 closed-loop episodes (2 000 control steps) of the checked-in tree.
bin_f32=$(build f32 "$PWD/firmware-example/src/policy.rs" target/figures-f32)
target/release/dtpo-train fly --firmware "$bin_f32" --tree firmware-example/tree.json --episodes 10 \
  --record "$work/frames.bin" > /dev/null
steps=2000

printf '%-8s %10s %10s %14s %14s %22s %16s\n' build ".text" ".rodata" "policy .text" "policy .rodata" "instructions/step" "steps/s"
for variant in f32 fixed; do
  bin=$(build "$variant" "$PWD/firmware-example/src/policy.rs" "target/figures-$variant")
  base=$(build "$variant" "$work/one-leaf.rs" "target/figures-$variant-one-leaf")
  t=$(text "$bin"); r=$(rodata "$bin")
  dt=$((t - $(text "$base"))); dr=$((r - $(rodata "$base")))
  ir() { valgrind --tool=callgrind --callgrind-out-file="$work/cg.out" "$bin" < "$1" > /dev/null 2> "$work/vg.log"
         callgrind_annotate "$work/cg.out" 2>/dev/null | awk '/PROGRAM TOTALS/ {gsub(",", "", $1); print $1}'; }
  full=$(ir "$work/frames.bin"); empty=$(ir /dev/null)
  per=$(( (full - empty) / steps ))
  sps=$(target/release/dtpo-train fly --firmware "$bin" --tree firmware-example/tree.json --episodes 1000 \
        | sed 's/.*"steps_per_second":\([0-9.]*\).*/\1/' | cut -d. -f1)
  printf '%-8s %10s %10s %14s %14s %22s %16s\n' "$variant" "$t" "$r" "$dt" "$dr" "$per" "$sps"
done
