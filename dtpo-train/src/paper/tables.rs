//! The markdown tables of the scripts' studies (`dtpo-train report DIR --table NAME`), made from
//! the runs' summary.json ([`RunSummary`]): the ablation of `--preset best`
//! ([`Study::Ablation`](crate::paper::sweep::Study::Ablation)), the per-plant results
//! (`ClassicControl`), the gymnasium bridge's runs (`GymBridge`) and the size study
//! (`Sizes`, [`sizes`], with a figure per plant: [`figures`]). A run without a readable
//! summary.json is left out, as it is not finished.

pub mod sizes;

use crate::paper::report::stats::median;
use crate::paper::sweep::ABLATION;
use crate::store::summary::{RunSummary, SUMMARY};
use anyhow::{Result, bail};
use std::fmt::Write as _;
use std::path::Path;

/// Which table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Table {
    /// One row per ablation setting: the final return per seed, mean ± standard error, before
    /// polishing, the first reach of −200 and the wall time.
    Ablation,
    /// One row per plant and algorithm: the median final return, per seed, the target, the
    /// median first reach and the longest run.
    ClassicControl,
    /// One row per run of the bridge study: its final return and wall time.
    Bridge,
    /// One table per plant of `DIR/<plant>/leaves<L>/seed<S>/`, one row per leaf budget: the
    /// median return over seeds, per seed, the worst seed, the median seconds per run and the
    /// leaves the trees have.
    Sizes,
}

/// A finished run: its setting (the path from the sweep directory to its `seed<N>` folder, `/`
/// between parts), seed and summary.
struct Finished {
    setting: String,
    seed: u64,
    summary: RunSummary,
}

/// Every `seed<N>/summary.json` under `dir`, by setting then seed.
fn finished_runs(dir: &Path) -> Result<Vec<Finished>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<Finished>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for entry in entries.flatten() {
            let path = entry.path();
            if !path.is_dir() {
                continue;
            }
            let name = entry.file_name().to_string_lossy().into_owned();
            match name.strip_prefix("seed").and_then(|n| n.parse::<u64>().ok()) {
                Some(seed) if path.join(SUMMARY).exists() => {
                    if let Ok(summary) = RunSummary::read(&path) {
                        let setting = dir.strip_prefix(root).unwrap_or(dir);
                        let parts: Vec<String> = setting
                            .components()
                            .map(|c| c.as_os_str().to_string_lossy().into_owned())
                            .collect();
                        out.push(Finished {
                            setting: parts.join("/"),
                            seed,
                            summary,
                        });
                    }
                }
                Some(_) => {}
                None => walk(root, &path, out),
            }
        }
    }
    if !dir.is_dir() {
        bail!("{}: not a directory", dir.display());
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort_by(|a, b| (&a.setting, a.seed).cmp(&(&b.setting, b.seed)));
    Ok(out)
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// The standard error of the mean (sample standard deviation over √n; 0 for one value).
fn sem(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let m = mean(x);
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() - 1) as f64;
    (var / x.len() as f64).sqrt()
}

fn joined(x: &[f64]) -> String {
    x.iter().map(|v| format!("{v:.1}")).collect::<Vec<_>>().join(", ")
}

/// The table `table` of the sweep directory `dir`, in markdown.
pub fn table(table: Table, dir: &Path) -> Result<String> {
    Ok(match table {
        Table::Ablation => ablation(&finished_runs(dir)?),
        Table::ClassicControl => classic_control(&finished_runs(dir)?),
        Table::Bridge => bridge(&finished_runs(dir)?),
        Table::Sizes => sizes::table(dir)?,
    })
}

/// Writes the figures of `table` for the sweep directory `dir` into `out` (created if needed)
/// and returns the PNGs' paths (an SVG is written beside each). Only [`Table::Sizes`] has
/// figures: `out/sizes-<plant>.png`.
pub fn figures(table: Table, dir: &Path, out: &Path) -> Result<Vec<std::path::PathBuf>> {
    match table {
        Table::Sizes => sizes::figures(dir, out),
        Table::Ablation | Table::ClassicControl | Table::Bridge => bail!("only the sizes table has figures"),
    }
}

fn ablation(runs: &[Finished]) -> String {
    let mut md = String::from(
        "| configuration | final return per seed | mean ± s.e. | before polishing (mean) | first eval ≥ −200 (steps / s) | wall s per run |\n\
         |---|---|---:|---:|---|---:|\n",
    );
    for (name, flags) in ABLATION {
        let rows: Vec<&RunSummary> = runs.iter().filter(|r| r.setting == *name).map(|r| &r.summary).collect();
        if rows.is_empty() {
            continue;
        }
        let finals: Vec<f64> = rows.iter().map(|r| r.mean_return).collect();
        let unpolished: Vec<f64> = rows
            .iter()
            .map(|r| r.unpolished_mean_return.unwrap_or(r.mean_return))
            .collect();
        let walls: Vec<f64> = rows.iter().map(|r| r.wall_seconds).collect();
        let first: Vec<String> = rows
            .iter()
            .map(|r| {
                r.first_reach_target.map_or("never".to_owned(), |f| {
                    format!("{:.2} M / {:.1}", f.timesteps as f64 / 1e6, f.wall_seconds)
                })
            })
            .collect();
        let label = if flags.is_empty() {
            "`--preset best` (all on)".to_owned()
        } else {
            format!("`{flags}`")
        };
        let _ = writeln!(
            md,
            "| {name}: {label} | {} | {:.1} ± {:.1} | {:.1} | {} | {:.0} |",
            joined(&finals),
            mean(&finals),
            sem(&finals),
            mean(&unpolished),
            first.join(", "),
            mean(&walls)
        );
    }
    md
}

fn classic_control(runs: &[Finished]) -> String {
    let mut md = String::from(
        "| plant | algorithm | median return (runs) | per seed | target | first reach, median (steps / s) | s per run, max |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut settings: Vec<&str> = runs.iter().map(|r| r.setting.as_str()).collect();
    settings.dedup();
    let mut rows: Vec<(String, String, String)> = Vec::new();
    for setting in settings {
        let of: Vec<&RunSummary> = runs
            .iter()
            .filter(|r| r.setting == setting)
            .map(|r| &r.summary)
            .collect();
        let (env, algo) = (of[0].env.clone(), of[0].algo.clone());
        let returns: Vec<f64> = of.iter().map(|r| r.mean_return).collect();
        let got: Vec<_> = of.iter().filter_map(|r| r.first_reach_target).collect();
        let reach = if got.is_empty() {
            "never".to_owned()
        } else {
            let ts: Vec<f64> = got.iter().map(|r| r.timesteps as f64).collect();
            let secs: Vec<f64> = got.iter().map(|r| r.wall_seconds).collect();
            format!(
                "{:.2} M / {:.1} s ({} of {})",
                median(&ts) / 1e6,
                median(&secs),
                got.len(),
                of.len()
            )
        };
        let target = of[0].target_return.map_or(String::new(), |t| format!("{t:?}"));
        let longest = of.iter().map(|r| r.wall_seconds).fold(f64::NEG_INFINITY, f64::max);
        let line = format!(
            "| {env} | {algo} | {:.1} ({}) | {} | {target} | {reach} | {longest:.0} |",
            median(&returns),
            of.len(),
            joined(&returns)
        );
        rows.push((env, algo, line));
    }
    rows.sort();
    for (_, _, line) in rows {
        md.push_str(&line);
        md.push('\n');
    }
    md
}

fn bridge(runs: &[Finished]) -> String {
    let mut md = String::from(
        "| run | plant | algorithm | seed | final return (episodes) | wall s |\n|---|---|---|---:|---:|---:|\n",
    );
    for r in runs {
        let s = &r.summary;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.1} ({}) | {:.1} |",
            r.setting, s.env, s.algo, r.seed, s.mean_return, s.episodes, s.wall_seconds
        );
    }
    md
}

#[cfg(test)]
mod tests;
