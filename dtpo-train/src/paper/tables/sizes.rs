//! The size study of issue 19 (`scripts/size-study.sh`): per plant, the held-out return at each
//! leaf budget, read from `DIR/<plant>/leaves<L>/seed<S>/summary.json`, as one markdown table per
//! plant and one figure per plant (`report --table sizes --figures OUT`). A seed directory
//! without a readable summary.json is left out and counted below its plant's table.

use super::median;
use crate::paper::report::plots::{self, SizeChart, SizePoint};
use crate::store::summary::RunSummary;
use anyhow::{Context, Result, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Issue 19's targets (its "Targets" table: the median over seeds of the deterministic tree's
/// return on 1000 held-out episodes), by plant; the size figures draw them as a reference line.
pub const SIZE_TARGETS: [(&str, f64); 7] = [
    ("CartPole-v1", 499.5),
    ("Acrobot-v1", -76.0),
    ("MountainCar-v0", -105.0),
    ("MountainCarContinuous-v0", 98.0),
    ("Pendulum-v1", -150.0),
    ("LunarLander-v3", 200.0),
    ("LunarLanderContinuous-v3", 210.0),
];

/// Issue 19's target for `plant`, if it has one.
pub fn size_target(plant: &str) -> Option<f64> {
    SIZE_TARGETS.iter().find(|(p, _)| *p == plant).map(|(_, t)| *t)
}

/// One leaf budget of a plant: its finished seeds (by seed) and the seed directories left out.
struct Budget {
    leaves: usize,
    runs: Vec<(u64, RunSummary)>,
    skipped: Vec<u64>,
}

/// One plant's directory: its budgets, ascending.
struct Plant {
    name: String,
    budgets: Vec<Budget>,
}

/// The subdirectories of `dir` named `<prefix><N>`, by N.
fn numbered(dir: &Path, prefix: &str) -> Vec<(u64, PathBuf)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<(u64, PathBuf)> = entries
        .flatten()
        .filter(|e| e.path().is_dir())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            Some((name.strip_prefix(prefix)?.parse().ok()?, e.path()))
        })
        .collect();
    out.sort();
    out
}

/// Every plant directory of `dir` with at least one `leaves<L>/seed<S>/` below it, by name.
fn plants(dir: &Path) -> Result<Vec<Plant>> {
    if !dir.is_dir() {
        bail!("{}: not a directory", dir.display());
    }
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)
        .with_context(|| dir.display().to_string())?
        .flatten()
    {
        if !entry.path().is_dir() {
            continue;
        }
        let mut budgets = Vec::new();
        for (leaves, path) in numbered(&entry.path(), "leaves") {
            let mut b = Budget {
                leaves: leaves as usize,
                runs: Vec::new(),
                skipped: Vec::new(),
            };
            for (seed, run) in numbered(&path, "seed") {
                match RunSummary::read(&run) {
                    Ok(s) => b.runs.push((seed, s)),
                    Err(_) => b.skipped.push(seed),
                }
            }
            if !b.runs.is_empty() || !b.skipped.is_empty() {
                budgets.push(b);
            }
        }
        if !budgets.is_empty() {
            out.push(Plant {
                name: entry.file_name().to_string_lossy().into_owned(),
                budgets,
            });
        }
    }
    if out.is_empty() {
        bail!("{}: no <plant>/leaves<L>/seed<S>/ run directories", dir.display());
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

fn returns(b: &Budget) -> Vec<f64> {
    b.runs.iter().map(|(_, s)| s.mean_return).collect()
}

/// The size study's tables, one per plant.
pub(super) fn table(dir: &Path) -> Result<String> {
    let mut md = String::new();
    for (i, plant) in plants(dir)?.iter().enumerate() {
        if i > 0 {
            md.push('\n');
        }
        let _ = writeln!(md, "### {}\n", plant.name);
        md.push_str(
            "| leaves | median return (seeds) | per seed | worst seed | median s per run | measured leaves |\n\
             |---:|---:|---|---:|---:|---|\n",
        );
        let mut skipped = Vec::new();
        for b in &plant.budgets {
            skipped.extend(b.skipped.iter().map(|s| format!("leaves{}/seed{s}", b.leaves)));
            if b.runs.is_empty() {
                continue;
            }
            let r = returns(b);
            let per_seed: Vec<String> = b
                .runs
                .iter()
                .map(|(seed, s)| format!("{seed}: {:.1}", s.mean_return))
                .collect();
            let (worst_seed, worst) = b
                .runs
                .iter()
                .map(|(seed, s)| (*seed, s.mean_return))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, f64::NAN));
            let secs: Vec<f64> = b.runs.iter().map(|(_, s)| s.wall_seconds).collect();
            let mut measured: Vec<usize> = b.runs.iter().filter_map(|(_, s)| s.leaves).collect();
            measured.sort_unstable();
            measured.dedup();
            let measured = if measured.is_empty() {
                "—".to_owned()
            } else {
                measured.iter().map(usize::to_string).collect::<Vec<_>>().join(" / ")
            };
            let _ = writeln!(
                md,
                "| {} | {:.1} ({}) | {} | {worst:.1} (seed {worst_seed}) | {:.1} | {measured} |",
                b.leaves,
                median(&r),
                r.len(),
                per_seed.join(", "),
                median(&secs),
            );
        }
        if !skipped.is_empty() {
            let _ = writeln!(
                md,
                "\n{} run(s) without a readable summary.json left out: {}.",
                skipped.len(),
                skipped.join(", ")
            );
        }
    }
    Ok(md)
}

/// Writes `out/sizes-<plant>.png` and `.svg` for every plant of the size study in `dir`;
/// returns the PNGs' paths.
pub(super) fn figures(dir: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let plants = plants(dir)?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut written = Vec::new();
    for plant in &plants {
        let points: Vec<SizePoint> = plant
            .budgets
            .iter()
            .filter(|b| !b.runs.is_empty())
            .map(|b| SizePoint {
                leaves: b.leaves,
                returns: returns(b),
            })
            .collect();
        let mut seeds: Vec<u64> = plant.budgets.iter().flat_map(|b| b.runs.iter().map(|r| r.0)).collect();
        seeds.sort_unstable();
        seeds.dedup();
        let mut episodes: Vec<usize> = plant
            .budgets
            .iter()
            .flat_map(|b| b.runs.iter().map(|r| r.1.episodes))
            .collect();
        episodes.sort_unstable();
        episodes.dedup();
        let episodes = episodes.iter().map(usize::to_string).collect::<Vec<_>>().join(" / ");
        let seeds = seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ");
        let chart = SizeChart {
            title: format!("{}: held-out return against tree size", plant.name),
            y_desc: "held-out return (mean over the final evaluation)".into(),
            points,
            target: size_target(&plant.name).map(|t| (t, format!("target (issue 19): {t}"))),
            notes: vec![
                format!(
                    "Each dot: one seed's deterministic tree on its final evaluation ({episodes} episodes from start states the run never saw); seeds {seeds}."
                ),
                "x: the leaf budget; a tree may have fewer leaves (the table's measured leaves). Line: median over seeds.".into(),
            ],
        };
        let (png, _) = plots::save(&chart, out, &format!("sizes-{}", plant.name))?;
        written.push(png);
    }
    Ok(written)
}
