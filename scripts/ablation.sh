#!/usr/bin/env bash
# The README's ablation of `--preset best`: each improvement switched off in turn, seeds 1–3.
# Usage: scripts/ablation.sh [OUT_DIR]   (default runs/ablation; SEEDS="1 2 3"; DTPO_TRAIN=binary)
# Runs are skipped when their summary.json exists. Needs python3 for the table at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/ablation}
seeds=${SEEDS:-1 2 3}
bin=${DTPO_TRAIN:-target/release/dtpo-train}
[ -n "${DTPO_TRAIN:-}" ] || cargo build -q --release -p dtpo-train

configs=(
  "best|"
  "no-bootstrap|--bootstrap-truncation false"
  "eta-1|--learning-rate 1"
  "no-critic-fix|--value-clip 0.2 --reward-scale 1"
  "one-candidate|--max-policy-updates 1"
  "fresh-selection|--selection fresh"
  "paper-budget|--max-iterations 2000"
)
for entry in "${configs[@]}"; do
  name=${entry%%|*}
  flags=${entry#*|}
  for s in $seeds; do
    dir="$out/$name/seed$s"
    [ -f "$dir/summary.json" ] && continue
    rm -rf "$dir"
    echo "==> $name seed $s: dtpo-train train --preset best --seed $s $flags"
    # shellcheck disable=SC2086
    "$bin" train --preset best --seed "$s" --out "$dir" --quiet $flags > /dev/null
  done
done

python3 - "$out" "${configs[@]}" <<'PY'
import json, statistics, sys
out, configs = sys.argv[1], sys.argv[2:]
print("| configuration | final return per seed | mean ± s.e. | before polishing (mean) | first eval ≥ −200 (steps / s) | wall s per run |")
print("|---|---|---:|---:|---|---:|")
for entry in configs:
    name, flags = entry.split("|", 1)
    rows = []
    for d in sorted(__import__("glob").glob(f"{out}/{name}/seed*/summary.json")):
        rows.append(json.load(open(d)))
    if not rows:
        continue
    finals = [r["mean_return"] for r in rows]
    unpol = [r.get("unpolished_mean_return", r["mean_return"]) for r in rows]
    se = statistics.stdev(finals) / len(finals) ** 0.5 if len(finals) > 1 else 0.0
    def first(r):
        f = r.get("first_reach_target") or r.get("first_reach_minus_200")
        return "never" if not f else f"{f['timesteps'] / 1e6:.2f} M / {f['wall_seconds']:.1f}"
    label = f"`{flags}`" if flags else "`--preset best` (all on)"
    print(f"| {name}: {label} | {', '.join(f'{x:.1f}' for x in finals)} | {statistics.mean(finals):.1f} ± {se:.1f} "
          f"| {statistics.mean(unpol):.1f} | {', '.join(first(r) for r in rows)} "
          f"| {statistics.mean(r['wall_seconds'] for r in rows):.0f} |")
PY
