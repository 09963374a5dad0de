#!/usr/bin/env bash
# The per-plant results of docs/results.md: every registered plant, seeds 1-5 by default, each
# with its own best preset (`dtpo-train train --env ID --seed S`), and CleanRL's PPO (and RPO on
# a box) beside it, 1000 held-out episodes per run; then a markdown table from the runs'
# summary.json files. Restartable: finished runs are kept.
# Usage: scripts/classic-control.sh [OUT_DIR] [SEEDS]   (default runs/classic-control 1-5)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/classic-control}
seeds=${2:-1-5}
cargo build -q --release -p dtpo-train
target/release/dtpo-train sweep --study classic-control --seeds "$seeds" --out "$out"
python3 - "$out" <<'PY'
import json, statistics, sys, pathlib
root = pathlib.Path(sys.argv[1])
print("| plant | algorithm | median return (runs) | per seed | target | first reach, median (steps / s) | s per run, max |")
print("|---|---|---|---|---|---|---|")
rows = []
for setting in sorted(p for p in root.iterdir() if p.is_dir()):
    runs = []
    for seed_dir in sorted(setting.glob("seed*"), key=lambda p: int(p.name[4:])):
        f = seed_dir / "summary.json"
        if f.exists():
            runs.append(json.loads(f.read_text()))
    if not runs:
        continue
    env = runs[0].get("env", setting.name)
    algo = runs[0].get("algo", "?")
    rets = [r["mean_return"] for r in runs]
    reach = [r.get("first_reach_target") or r.get("first_reach_minus_200") for r in runs]
    target = runs[0].get("target_return")
    got = [x for x in reach if x]
    reach_text = "never"
    if got:
        reach_text = (f"{statistics.median(x['timesteps'] for x in got) / 1e6:.2f} M / "
                      f"{statistics.median(x['wall_seconds'] for x in got):.1f} s ({len(got)} of {len(runs)})")
    rows.append((env, algo, f"| {env} | {algo} | {statistics.median(rets):.1f} ({len(runs)}) | "
                 + ", ".join(f"{x:.1f}" for x in rets)
                 + f" | {target if target is not None else ''} | {reach_text} | {max(r['wall_seconds'] for r in runs):.0f} |"))
for _, _, line in sorted(rows):
    print(line)
PY
