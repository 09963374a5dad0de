//! The experiment report: turns a sweep directory into `report.md` with the paper's tables
//! (Tables 1–2 and a method comparison) and figures (3–7), each figure as SVG and PNG in
//! `plots/`.
//!
//! A sweep directory holds one directory per setting and one per seed below it:
//! `DIR/<setting>/seed<N>/` with the files of [`crate::store::run`] (`summary.json` once finished,
//! `metrics.csv`, `config.json`, `tree.json`). Settings are recognised by name — `dtpo-k<K>`
//! (Table 1), `dtpo-k<K>-zero` (Table 2), `dtpo-c`, `rpo`, `ppo` — or, failing that, by what their
//! `summary.json` / `config.json` say. Runs without `summary.json` are listed as incomplete and
//! left out of every table and figure.
//!
//! Statistics: a run's final return is its `mean_return` (the deterministic policy on the final
//! evaluation's start states); a setting's figure is the mean over seeds ± the standard error
//! (sample standard deviation with n − 1, over √n). Learning curves are averaged over seeds on
//! the x range all seeds cover, after linear interpolation onto a common grid when their x
//! values differ.

mod data;
pub(crate) mod plots;
pub(crate) mod stats;
mod tree;

#[cfg(test)]
mod tests;

use crate::store::artifacts::{read_policy, write_atomic};
use crate::tools::commands;
use anyhow::{Context, Result};
use data::{Kind, Point, Run, Setting, Summary, Sweep};
use plots::{BoxChart, BoxItem, BoxSeries, CurveChart, Line};
use stats::{BoxStats, mean, mean_curve, sem};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The report's file name inside the sweep directory.
pub const REPORT: &str = "report.md";
/// The folder of plots inside the sweep directory.
pub const PLOTS: &str = "plots";

/// The paper's Table 1 (discrete DTPO, 16 leaves, 1500 iterations × 10 000 steps, 6 seeds):
/// (K, mean, standard error) of the undiscounted return.
pub const PAPER_TABLE_1: [(usize, f64, f64); 12] = [
    (2, -684.43, 39.08),
    (3, -500.10, 95.11),
    (4, -774.58, 104.34),
    (5, -779.59, 129.49),
    (6, -1116.45, 30.75),
    (7, -826.87, 140.26),
    (8, -938.91, 141.85),
    (9, -812.78, 122.14),
    (10, -927.48, 141.71),
    (16, -1051.62, 48.65),
    (32, -974.23, 126.89),
    (64, -1029.37, 119.22),
];

/// The paper's Table 2 (even K plus the zero torque; otherwise as Table 1).
pub const PAPER_TABLE_2: [(usize, f64, f64); 7] = [
    (4, -885.72, 134.51),
    (6, -1022.33, 113.61),
    (8, -952.50, 85.84),
    (10, -905.43, 93.55),
    (16, -1090.20, 45.48),
    (32, -1090.60, 36.54),
    (64, -1047.21, 82.19),
];

/// Points of the common x grid when seeds' curves have to be interpolated.
const GRID_POINTS: usize = 400;
/// Larger trees are left to Graphviz (the PNG would be tens of thousands of pixels wide).
const MAX_DRAWN_LEAVES: usize = 128;

/// Reads the sweep in `dir`, writes `dir/report.md` and the figures in `dir/plots/`, and returns
/// the report's path. Fails with a message naming `dir` when it holds no runs.
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    let sweep = Sweep::load(dir)?;
    let plot_dir = dir.join(PLOTS);
    std::fs::create_dir_all(&plot_dir).with_context(|| format!("{}: cannot create", plot_dir.display()))?;
    let mut r = Report {
        sweep: &sweep,
        plot_dir,
        md: String::new(),
    };
    r.write()?;
    let path = dir.join(REPORT);
    write_atomic(&path, r.md.as_bytes()).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(path)
}

/// One learning-curve figure: which settings, against what.
struct CurveFigure {
    stem: &'static str,
    heading: &'static str,
    title: &'static str,
    pick: fn(Kind) -> bool,
    wall: bool,
}

struct Report<'a> {
    sweep: &'a Sweep,
    plot_dir: PathBuf,
    md: String,
}

/// `mean ± s.e.` over seeds, or the single value.
fn pm(xs: &[f64]) -> String {
    match (mean(xs), sem(xs)) {
        (Some(m), Some(s)) => format!("{m:.2} ± {s:.2}"),
        (Some(m), None) => format!("{m:.2} (1 seed)"),
        _ => "—".into(),
    }
}

fn steps(x: f64) -> String {
    if x >= 1e6 {
        format!("{:.2} M", x / 1e6)
    } else if x >= 1e4 {
        format!("{:.1} k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

fn secs(x: f64) -> String {
    if x >= 100.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// `1–6`, or `1, 2, 5`.
fn seed_list(seeds: &[u64]) -> String {
    let contiguous = seeds.windows(2).all(|w| w[1] == w[0] + 1);
    match seeds {
        [] => "—".into(),
        [one] => one.to_string(),
        [first, .., last] if contiguous => format!("{first}–{last}"),
        _ => seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
    }
}

fn cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The distinct values of `f` over the runs, joined.
fn distinct<T: Ord + ToString>(runs: &[Run], f: impl Fn(&Run) -> Option<T>) -> String {
    let set: BTreeSet<T> = runs.iter().filter_map(f).collect();
    if set.is_empty() {
        "—".into()
    } else {
        set.iter().map(T::to_string).collect::<Vec<_>>().join(" / ")
    }
}

fn budget(run: &Run, kind: Kind) -> Option<String> {
    let c = run.config.as_ref();
    if kind.is_tree() || c.and_then(|c| c.get("max_iterations")).is_some() {
        let it = run.config_u64("max_iterations")?;
        let batch = run.config_u64("simulation_steps")?;
        return Some(format!("{it} it. × {batch} steps = {}", steps((it * batch) as f64)));
    }
    if let Some(total) = run.config_u64("total_timesteps") {
        let batch = run
            .config_u64("num_steps")
            .map_or(String::new(), |b| format!(" (batches of {b})"));
        return Some(format!("{} steps{batch}", steps(total as f64)));
    }
    run.done()
        .and_then(|s| s.timesteps)
        .map(|t| format!("{} steps (ran)", steps(t as f64)))
}

/// How often a setting evaluated during training, e.g. "every 10 iterations, 50 episodes".
fn eval_cadence(s: &Setting) -> Option<String> {
    let mut every: Vec<u64> = s
        .complete()
        .filter_map(|(r, _)| r.metrics.as_ref()?.eval_every())
        .collect();
    every.sort_unstable();
    let every = every.get(every.len() / 2).copied();
    let episodes = s.runs.iter().find_map(|r| r.config_u64("eval_episodes"));
    let it = match every {
        Some(1) => "every iteration".to_owned(),
        Some(n) => format!("every {n} iterations"),
        None => return None,
    };
    Some(match episodes {
        Some(e) => format!("{it}, {e} episodes"),
        None => it,
    })
}

impl<'a> Report<'a> {
    fn line(&mut self, s: impl AsRef<str>) {
        self.md.push_str(s.as_ref());
        self.md.push('\n');
    }

    fn write(&mut self) -> Result<()> {
        self.line("# DTPO experiment report");
        self.line("");
        self.line(format!(
            "Sweep directory `{}`; written by `dtpo-train report`. Figures are in `{PLOTS}/` as PNG \
             (embedded below) and SVG.",
            self.sweep.dir.display()
        ));
        self.line("");
        self.sweep_section();
        self.incomplete_section();
        self.table(false);
        self.figure_3()?;
        self.table(true);
        self.comparison();
        self.curves()?;
        self.figure_7()?;
        self.all_runs();
        Ok(())
    }

    fn episodes_text(&self, settings: &[&Setting]) -> String {
        let set: BTreeSet<u64> = settings
            .iter()
            .flat_map(|s| s.complete().filter_map(|(_, sum)| sum.episodes()))
            .collect();
        match (set.first(), set.last()) {
            (Some(a), Some(b)) if a == b => format!("{a} episodes"),
            (Some(a), Some(b)) => format!("{a}–{b} episodes"),
            _ => "episodes as recorded".into(),
        }
    }

    fn sweep_section(&mut self) {
        self.line("## Sweep");
        self.line("");
        self.line("| setting | method | seeds (finished / found) | budget per run | leaf limit | leaves of the final trees | final evaluation |");
        self.line("|---|---|---|---|---|---|---|");
        let sweep: &'a Sweep = self.sweep;
        for s in &sweep.settings {
            let seeds: Vec<u64> = s.runs.iter().map(|r| r.seed).collect();
            let leaves: Vec<f64> = s.complete().filter_map(|(_, x)| x.leaves).map(|l| l as f64).collect();
            let leaves = match (leaves.first(), leaves.iter().all(|l| Some(l) == leaves.first())) {
                (None, _) => "—".to_owned(),
                (Some(l), true) => format!("{l}"),
                (Some(_), false) => format!("mean {:.1}", mean(&leaves).unwrap_or(f64::NAN)),
            };
            let row = format!(
                "| `{}` | {} | {} ({} / {}) | {} | {} | {} | {} |",
                cell(&s.name),
                cell(&s.method_text()),
                seed_list(&seeds),
                s.n_complete(),
                s.runs.len(),
                cell(&distinct(&s.runs, |r| budget(r, s.kind))),
                distinct(&s.runs, |r| r.config_u64("max_leaf_nodes")),
                leaves,
                distinct(&s.runs, |r| r
                    .done()
                    .and_then(Summary::episodes)
                    .map(|e| format!("{e} episodes"))),
            );
            self.line(row);
        }
        self.line("");
        self.line(
            "Final return of a run: the mean undiscounted return of its deterministic policy (tree: leaf \
             mean or most likely action; RPO/PPO: the actor's mean) on the final evaluation's start \
             states, which depend only on the seed, so every method of a seed faces the same start \
             states. Tables give the mean over seeds ± the standard error over seeds (sample standard \
             deviation with n − 1, divided by √n).",
        );
        self.line("");
    }

    fn incomplete_section(&mut self) {
        let sweep: &'a Sweep = self.sweep;
        let rows: Vec<(&Setting, &Run)> = sweep
            .settings
            .iter()
            .flat_map(|s| s.runs.iter().filter(|r| r.done().is_none()).map(move |r| (s, r)))
            .collect();
        if rows.is_empty() {
            return;
        }
        self.line("## Incomplete runs");
        self.line("");
        self.line(format!(
            "{} run(s) have no readable `summary.json` and are left out of every table and figure.",
            rows.len()
        ));
        self.line("");
        self.line("| setting | seed | state | progress |");
        self.line("|---|---|---|---|");
        let lines: Vec<String> = rows
            .iter()
            .map(|(s, r)| {
                let progress = match &r.metrics {
                    Some(m) => format!(
                        "{} iterations logged{}",
                        m.rows,
                        m.last_timesteps
                            .map_or(String::new(), |t| format!(", {} steps", steps(t)))
                    ),
                    None => "no metrics.csv".into(),
                };
                format!(
                    "| `{}` | {} | incomplete: {} | {} |",
                    cell(&s.name),
                    r.seed,
                    cell(r.problem.as_deref().unwrap_or("?")),
                    progress
                )
            })
            .collect();
        for l in lines {
            self.line(l);
        }
        self.line("");
    }

    /// Table 1 (`zero == false`) or Table 2.
    fn table(&mut self, zero: bool) {
        let sweep: &'a Sweep = self.sweep;
        let settings: Vec<&Setting> = sweep
            .of_kind(|k| matches!(k, Kind::Discrete { zero: z, .. } if z == zero))
            .into_iter()
            .filter(|s| s.n_complete() > 0)
            .collect();
        if settings.is_empty() {
            return;
        }
        let paper: &[(usize, f64, f64)] = if zero { &PAPER_TABLE_2 } else { &PAPER_TABLE_1 };
        if zero {
            self.line("## Table 2: even K plus the zero action");
            self.line("");
            self.line(
                "Discrete DTPO on K evenly spaced torques in [−2, 2] with a zero torque added (K + 1 \
                 actions), Pendulum-v1.",
            );
        } else {
            self.line("## Table 1: discretization");
            self.line("");
            self.line("Discrete DTPO on K evenly spaced torques in [−2, 2], Pendulum-v1.");
        }
        self.line("");
        let head = if zero { "actions K (plus 0-action)" } else { "actions K" };
        self.line(format!(
            "| {head} | ours: final return, mean ± s.e. over seeds | seeds | paper (6 seeds) |"
        ));
        self.line("|---:|---:|---:|---:|");
        let rows: Vec<String> = settings
            .iter()
            .map(|s| {
                let Kind::Discrete { k, .. } = s.kind else {
                    unreachable!()
                };
                let p = paper
                    .iter()
                    .find(|(pk, _, _)| *pk == k)
                    .map_or("—".into(), |(_, m, e)| format!("{m:.2} ± {e:.2}"));
                let name = if s.name == format!("dtpo-k{k}{}", if zero { "-zero" } else { "" }) {
                    String::new()
                } else {
                    format!(" (`{}`)", cell(&s.name))
                };
                format!("| {k}{name} | {} | {} | {p} |", pm(&s.final_returns()), s.n_complete())
            })
            .collect();
        for l in rows {
            self.line(l);
        }
        self.line("");
        let episodes = self.episodes_text(&settings);
        self.line(format!(
            "Ours: per seed, the final return over {episodes}; budgets as in the sweep table. Paper: \
             Table {} (16 leaves, 10 000 steps × 1500 iterations, seeds 1–6).",
            if zero { 2 } else { 1 }
        ));
        self.line("");
    }

    fn figure_3(&mut self) -> Result<()> {
        let sweep: &'a Sweep = self.sweep;
        let discrete = sweep.of_kind(|k| matches!(k, Kind::Discrete { .. }));
        let discrete: Vec<&Setting> = discrete.into_iter().filter(|s| s.n_complete() > 0).collect();
        if discrete.is_empty() {
            return Ok(());
        }
        let ks: BTreeSet<usize> = discrete
            .iter()
            .filter_map(|s| match s.kind {
                Kind::Discrete { k, .. } => Some(k),
                _ => None,
            })
            .collect();
        let ks: Vec<usize> = ks.into_iter().collect();
        let mut series = Vec::new();
        for (zero, label, color) in [
            (false, "K actions", plots::BLUE),
            (true, "K actions + zero", plots::ORANGE),
        ] {
            let items: Vec<BoxItem> = discrete
                .iter()
                .filter_map(|s| match s.kind {
                    Kind::Discrete { zero: z, k } if z == zero => Some((s, k)),
                    _ => None,
                })
                .map(|(s, k)| {
                    let pooled: Vec<f64> = s.complete().flat_map(|(_, x)| x.returns.iter().copied()).collect();
                    let paper = if zero { &PAPER_TABLE_2[..] } else { &PAPER_TABLE_1[..] };
                    BoxItem {
                        category: ks.iter().position(|x| *x == k).unwrap_or(0),
                        stats: BoxStats::of(&pooled),
                        seed_means: s.final_returns(),
                        paper: paper.iter().find(|p| p.0 == k).map(|p| p.1),
                    }
                })
                .collect();
            if !items.is_empty() {
                series.push(BoxSeries {
                    label: label.into(),
                    color,
                    items,
                });
            }
        }
        let seeds = discrete.iter().map(|s| s.n_complete()).max().unwrap_or(0);
        let episodes = self.episodes_text(&discrete);
        let chart = BoxChart {
            title: "Figure 3: return distribution per action resolution (discrete DTPO)".into(),
            x_desc: "action resolution K (evenly spaced torques in [-2, 2] N·m)".into(),
            y_desc: "undiscounted return per episode".into(),
            categories: ks.iter().map(usize::to_string).collect(),
            series,
            notes: vec![
                format!(
                    "Final evaluation: deterministic policy, same start states for every method, {episodes} per run; up to {seeds} seeds per K."
                ),
                "Boxes: per-episode returns pooled over seeds (quartiles and median; whiskers 1.5 IQR; outliers not drawn). Dots: per-seed mean.".into(),
            ],
        };
        let (png, _) = plots::save(&chart, &self.plot_dir, "fig3-discretization")?;
        self.line("## Figure 3: return distribution per action resolution");
        self.line("");
        self.embed(&png, "Figure 3");
        self.line(format!(
            "Box plots of the per-episode final-evaluation returns ({episodes} per run) pooled over the seeds of \
             each K (box: quartiles, bar: median, whiskers: the most extreme returns within 1.5 IQR; outliers \
             are not drawn); dots: each seed's mean return (the values averaged in Tables 1–2); crosses: the \
             paper's means."
        ));
        self.line("");
        Ok(())
    }

    fn embed(&mut self, png: &Path, alt: &str) {
        let name = png
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("plot.png")
            .to_owned();
        let svg = name.replace(".png", ".svg");
        self.line(format!("![{alt}]({PLOTS}/{name})"));
        self.line("");
        self.line(format!("([SVG]({PLOTS}/{svg}))"));
        self.line("");
    }

    fn methods(&self) -> Vec<&'a Setting> {
        let sweep: &'a Sweep = self.sweep;
        sweep
            .of_kind(|k| !matches!(k, Kind::Discrete { .. }))
            .into_iter()
            .filter(|s| s.n_complete() > 0)
            .collect()
    }

    fn comparison(&mut self) {
        let methods = self.methods();
        if methods.is_empty() {
            return;
        }
        self.line("## Comparison of methods");
        self.line("");
        self.line(
            "| method | seeds | final return, mean ± s.e. over seeds | first reach of −200: timesteps | \
             first reach of −200: wall seconds | seeds that reached −200 | timesteps per run | wall seconds per run |",
        );
        self.line("|---|---:|---:|---:|---:|---:|---:|---:|");
        let mut rows = Vec::new();
        for s in &methods {
            let done: Vec<&Summary> = s.complete().map(|(_, x)| x).collect();
            let reach: Vec<(Option<u64>, Option<f64>)> = done.iter().filter_map(|x| x.first_reach).collect();
            let reach_ts: Vec<f64> = reach.iter().filter_map(|r| r.0).map(|t| t as f64).collect();
            let reach_s: Vec<f64> = reach.iter().filter_map(|r| r.1).collect();
            let total_ts: Vec<f64> = done.iter().filter_map(|x| x.timesteps).map(|t| t as f64).collect();
            let total_s: Vec<f64> = done.iter().filter_map(|x| x.wall_seconds).collect();
            let opt = |v: Option<f64>, f: fn(f64) -> String| v.map_or("—".to_owned(), f);
            rows.push(format!(
                "| {} | {} | {} | {} | {} | {} of {} | {} | {} |",
                cell(&s.label()),
                done.len(),
                pm(&s.final_returns()),
                opt(mean(&reach_ts), steps),
                opt(mean(&reach_s), secs),
                reach.len(),
                done.len(),
                opt(mean(&total_ts), steps),
                opt(mean(&total_s), secs),
            ));
        }
        for r in rows {
            self.line(r);
        }
        self.line("");
        self.line(
            "First reach of −200: as recorded in each run's `summary.json` (trees: the first in-training \
             evaluation at or above −200); the timesteps and seconds are means over the seeds that reached \
             it. Timesteps and wall seconds per run: means over seeds of the whole run (training only). \
             Discrete DTPO settings are in Tables 1–2 and the per-run table.",
        );
        self.line("");
        let ma: Vec<String> = methods
            .iter()
            .filter_map(|s| {
                let done = s.n_complete();
                let at: Vec<f64> = s
                    .complete()
                    .filter_map(|(_, x)| x.ma20_reach)
                    .map(|t| t as f64)
                    .collect();
                Some(format!(
                    "{} at {} steps (mean over the {} of {done} seeds that reached it)",
                    s.label(),
                    steps(mean(&at)?),
                    at.len()
                ))
            })
            .collect();
        if !ma.is_empty() {
            self.line(format!(
                "The 20-episode moving average of the training-episode returns first reached −200 (the \
                 criterion behind the paper's Figure 4): {}.",
                ma.join("; ")
            ));
            self.line("");
        }
    }

    /// A learning-curve line for each setting: (mean eval line, optional dashed training line).
    fn curve_lines(&self, s: &Setting, color: plotters::style::RGBColor, wall: bool, train: bool) -> Vec<Line> {
        let xy = |p: &Point| (if wall { p.wall_seconds } else { p.timesteps }, p.value);
        let eval: Vec<Vec<(f64, f64)>> = s
            .complete()
            .filter_map(|(r, _)| r.metrics.as_ref())
            .map(|m| m.eval.iter().map(xy).collect::<Vec<_>>())
            .filter(|v| !v.is_empty())
            .collect();
        let mut lines = Vec::new();
        if let Some(c) = mean_curve(&eval, GRID_POINTS) {
            let band = (c.seeds > 1).then(|| {
                let e: Vec<f64> = c.sem.iter().map(|s| s.unwrap_or(0.0)).collect();
                (
                    c.mean.iter().zip(&e).map(|(m, e)| m - e).collect(),
                    c.mean.iter().zip(&e).map(|(m, e)| m + e).collect(),
                )
            });
            let what = if c.seeds > 1 {
                format!("mean ± s.e. over {} seeds", c.seeds)
            } else {
                "1 seed".into()
            };
            lines.push(Line {
                label: format!("{}: evaluation return ({what})", s.label()),
                color,
                x: c.x,
                y: c.mean,
                band,
                dashed: false,
            });
        }
        if train {
            let tr: Vec<Vec<(f64, f64)>> = s
                .complete()
                .filter_map(|(r, _)| r.metrics.as_ref())
                .map(|m| m.train.iter().map(xy).collect::<Vec<_>>())
                .filter(|v| !v.is_empty())
                .collect();
            if let Some(c) = mean_curve(&tr, GRID_POINTS) {
                lines.push(Line {
                    label: format!(
                        "{}: training-episode return ({})",
                        s.label(),
                        if c.seeds > 1 {
                            format!("mean over {} seeds", c.seeds)
                        } else {
                            "1 seed".into()
                        }
                    ),
                    color,
                    x: c.x,
                    y: c.mean,
                    band: None,
                    dashed: true,
                });
            }
        }
        lines
    }

    fn cadence_note(settings: &[&Setting]) -> String {
        let parts: Vec<String> = settings
            .iter()
            .filter_map(|s| Some(format!("{} {}", s.label(), eval_cadence(s)?)))
            .collect();
        format!(
            "In-training evaluation of the deterministic policy: {}.",
            if parts.is_empty() {
                "as logged".to_owned()
            } else {
                parts.join("; ")
            }
        )
    }

    fn curves(&mut self) -> Result<()> {
        let methods = self.methods();
        let color = |s: &Setting, i: usize| match s.kind {
            Kind::Rpo => plots::BLUE,
            Kind::DtpoC => plots::ORANGE,
            Kind::Ppo => plots::GREEN,
            _ => plots::PALETTE[(i + 3) % plots::PALETTE.len()],
        };
        // Several settings of one kind: give the later ones other colours.
        let mut used = Vec::new();
        let colors: Vec<plotters::style::RGBColor> = methods
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let mut c = color(s, i);
                let mut j = 0;
                while used.contains(&c) && j < plots::PALETTE.len() {
                    c = plots::PALETTE[(i + j) % plots::PALETTE.len()];
                    j += 1;
                }
                used.push(c);
                c
            })
            .collect();
        let interp_note = "Curves: mean over seeds on the x range every seed covers (seeds interpolated linearly onto a common grid where their x values differ); band: ± s.e. over seeds.";
        let figures = [
            CurveFigure {
                stem: "fig4-rpo-timesteps",
                heading: "Figure 4: RPO / PPO return against timesteps",
                title: "Figure 4: RPO and PPO, return against timesteps",
                pick: |k| matches!(k, Kind::Rpo | Kind::Ppo),
                wall: false,
            },
            CurveFigure {
                stem: "fig5-dtpo-c-timesteps",
                heading: "Figure 5: DTPO-c return against timesteps",
                title: "Figure 5: DTPO-c, return against timesteps",
                pick: |k| k == Kind::DtpoC,
                wall: false,
            },
            CurveFigure {
                stem: "fig6-wall-clock",
                heading: "Figure 6: return against wall-clock time",
                title: "Figure 6: return against wall-clock seconds",
                pick: |_| true,
                wall: true,
            },
        ];
        for CurveFigure {
            stem,
            heading,
            title,
            pick,
            wall,
        } in figures
        {
            let chosen: Vec<(usize, &Setting)> = methods
                .iter()
                .enumerate()
                .filter(|(_, s)| pick(s.kind))
                .map(|(i, s)| (i, *s))
                .collect();
            let mut lines = Vec::new();
            for (i, s) in &chosen {
                let train = !wall && matches!(s.kind, Kind::Rpo | Kind::Ppo);
                lines.extend(self.curve_lines(s, colors[*i], wall, train));
            }
            if lines.is_empty() {
                continue;
            }
            let max_x = lines.iter().flat_map(|l| l.x.iter().copied()).fold(0.0, f64::max);
            let (scale, unit) = if wall {
                (1.0, "seconds".to_owned())
            } else {
                plots::x_scale(max_x, "environment steps")
            };
            let x_desc = if wall {
                "wall-clock training time (s)".to_owned()
            } else {
                format!("timesteps ({unit})")
            };
            let settings: Vec<&Setting> = chosen.iter().map(|(_, s)| *s).collect();
            let chart = CurveChart {
                title: title.into(),
                x_desc,
                y_desc: "undiscounted return per episode".into(),
                x_scale: scale,
                lines,
                hline: Some((-200.0, "return -200 (the paper's target)".into())),
                notes: vec![Self::cadence_note(&settings), interp_note.into()],
            };
            let (png, _) = plots::save(&chart, &self.plot_dir, stem)?;
            self.line(format!("## {heading}"));
            self.line("");
            self.embed(&png, heading);
            let mut caption = format!(
                "Mean undiscounted return of the in-training evaluation ({}) against {}, mean over seeds \
                 with a ± standard-error band.",
                settings
                    .iter()
                    .filter_map(|s| Some(format!("{}: {}", s.label(), eval_cadence(s)?)))
                    .collect::<Vec<_>>()
                    .join("; "),
                if wall {
                    "wall-clock seconds of training"
                } else {
                    "environment steps"
                }
            );
            if !wall && settings.iter().any(|s| matches!(s.kind, Kind::Rpo | Kind::Ppo)) {
                caption.push_str(
                    " Dashed: the mean return of the stochastic training episodes that ended in each iteration.",
                );
            }
            if wall {
                caption.push_str(" Wall seconds are as measured on the machine that ran the sweep.");
            }
            self.line(caption);
            self.line("");
        }
        Ok(())
    }

    fn figure_7(&mut self) -> Result<()> {
        let sweep: &'a Sweep = self.sweep;
        let best = |pred: fn(Kind) -> bool| {
            sweep
                .of_kind(pred)
                .into_iter()
                .flat_map(|s| s.complete().map(move |(r, x)| (s, r, x)))
                .filter(|(_, r, _)| r.tree_path().exists())
                .max_by(|a, b| a.2.mean_return.total_cmp(&b.2.mean_return))
        };
        let Some((setting, run, summary)) = best(|k| k == Kind::DtpoC).or_else(|| best(Kind::is_tree)) else {
            return Ok(());
        };
        self.line("## Figure 7: the best final tree");
        self.line("");
        let (policy, doc) = match read_policy(&run.tree_path()) {
            Ok(loaded) => (loaded.policy, loaded.doc),
            Err(e) => {
                self.line(format!(
                    "The best run's tree could not be read: {}",
                    cell(&format!("{e:#}"))
                ));
                self.line("");
                return Ok(());
            }
        };
        let dot_path = self.plot_dir.join("fig7-tree.dot");
        std::fs::write(&dot_path, commands::dot(&doc, &policy)).with_context(|| format!("{}", dot_path.display()))?;
        let leaves = doc.tree.n_leaves();
        let sem_text = summary.sem_return.map_or(String::new(), |s| format!(" ± {s:.2}"));
        let what = format!(
            "{} seed {}: final return {:.2}{sem_text} over {} episodes, {leaves} leaves, depth {}",
            setting.label(),
            run.seed,
            summary.mean_return,
            summary.episodes().map_or("?".into(), |e| e.to_string()),
            doc.tree.depth()
        );
        self.line(format!(
            "The run with the highest final return among the {} runs: {what}.",
            if setting.kind == Kind::DtpoC { "DTPO-c" } else { "tree" }
        ));
        self.line("");
        if leaves <= MAX_DRAWN_LEAVES {
            let fig = tree::TreeFigure::new(
                &doc,
                &policy,
                format!("Figure 7: {what}"),
                vec![format!(
                    "Drawn by dtpo-train report (plotters). Features: cos_theta, sin_theta, theta_dot (rad/s); τ: torque (N·m); {}.",
                    if matches!(policy, crate::sim::policy::Policy::Continuous { .. }) {
                        "σ: the leaf's standard deviation (unused by the deterministic policy)"
                    } else {
                        "p: probability of the chosen action"
                    }
                )],
            )?;
            let (png, _) = plots::save(&fig, &self.plot_dir, "fig7-tree")?;
            self.embed(&png, "Figure 7");
            self.line(
                "Drawn directly with plotters as boxes and lines (left child: the condition holds; right: it \
                 does not). Splits read `feature ≤ threshold` (4 decimals; the exact `f32` thresholds are in the \
                 listing below); leaves give the torque τ and σ (DTPO-c) or the action's probability p, and the \
                 share of the last fit's training samples.",
            );
            self.line("");
        } else {
            self.line(format!(
                "The tree has {leaves} leaves, more than the {MAX_DRAWN_LEAVES} drawn here; see the Graphviz \
                 source and the rules below."
            ));
            self.line("");
        }
        let graphviz = self.plot_dir.join("fig7-tree-graphviz.png");
        let rendered = std::process::Command::new("dot")
            .arg("-Tpng")
            .arg(&dot_path)
            .arg("-o")
            .arg(&graphviz)
            .output()
            .is_ok_and(|o| o.status.success());
        if rendered {
            self.line(format!(
                "Graphviz rendering of the same tree: [fig7-tree-graphviz.png]({PLOTS}/fig7-tree-graphviz.png) \
                 (from [fig7-tree.dot]({PLOTS}/fig7-tree.dot))."
            ));
        } else {
            self.line(format!(
                "Graphviz source: [fig7-tree.dot]({PLOTS}/fig7-tree.dot) (`dot` was not found, so it was not \
                 rendered; `dot -Tpng {PLOTS}/fig7-tree.dot -o tree.png`)."
            ));
        }
        self.line("");
        let tree_path = run.tree_path();
        let shown = tree_path.strip_prefix(&sweep.dir).unwrap_or(&tree_path);
        self.line(format!("The tree as rules (`dtpo-train show {}`):", shown.display()));
        self.line("");
        self.line("```text");
        self.md.push_str(&commands::rules(&doc, &policy));
        self.line("```");
        self.line("");
        Ok(())
    }

    fn all_runs(&mut self) {
        self.line("## All runs");
        self.line("");
        self.line(
            "| setting | seed | final return ± s.e.m. (episodes) | iterations | timesteps | wall seconds | \
             first reach of −200 (timesteps / s) | leaves |",
        );
        self.line("|---|---:|---:|---:|---:|---:|---:|---:|");
        let mut rows = Vec::new();
        let sweep: &'a Sweep = self.sweep;
        for s in &sweep.settings {
            for r in &s.runs {
                let row = match r.done() {
                    None => format!("| `{}` | {} | incomplete | | | | | |", cell(&s.name), r.seed),
                    Some(x) => {
                        let opt_u = |v: Option<u64>| v.map_or("—".to_owned(), |v| v.to_string());
                        let reach = match x.first_reach {
                            Some((t, w)) => format!(
                                "{} / {}",
                                t.map_or("?".into(), |t| steps(t as f64)),
                                w.map_or("?".into(), secs)
                            ),
                            None => "not reached".into(),
                        };
                        format!(
                            "| `{}` | {} | {:.2}{} ({}) | {} | {} | {} | {} | {} |",
                            cell(&s.name),
                            r.seed,
                            x.mean_return,
                            x.sem_return.map_or(String::new(), |e| format!(" ± {e:.2}")),
                            opt_u(x.episodes()),
                            opt_u(x.iterations),
                            x.timesteps.map_or("—".into(), |t| steps(t as f64)),
                            x.wall_seconds.map_or("—".into(), secs),
                            reach,
                            opt_u(x.leaves),
                        )
                    }
                };
                rows.push(row);
            }
        }
        for r in rows {
            self.line(r);
        }
        self.line("");
    }
}
