//! Reading a sweep directory: `DIR/<setting>/seed<N>/` with `summary.json` (a
//! [`RunSummary`], read with serde), `metrics.csv` and `config.json`, the last two read
//! defensively (a missing key is `None`, a malformed row is skipped).

use crate::store::run::{CONFIG, METRICS, SUMMARY, TREE};
use crate::store::summary::RunSummary;
use anyhow::{Context, Result, bail};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// What a setting is, from its directory name (or, failing that, its runs' files).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Kind {
    /// Discrete DTPO on a K-grid, with the zero torque added (Table 2) or not (Table 1).
    Discrete {
        /// Added zero action.
        zero: bool,
        /// Grid size K.
        k: usize,
    },
    /// DTPO-c.
    DtpoC,
    /// RPO.
    Rpo,
    /// PPO.
    Ppo,
    /// Anything else.
    Other,
}

impl Kind {
    /// From a setting name: `dtpo-k<K>[-zero]`, `dtpo-c…`, `rpo…`, `ppo…`.
    pub(crate) fn from_name(name: &str) -> Option<Kind> {
        let lower = name.to_ascii_lowercase();
        if let Some(rest) = lower.strip_prefix("dtpo-k") {
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            let tail = &rest[digits.len()..];
            let k = digits.parse().ok()?;
            return match tail {
                "" => Some(Kind::Discrete { zero: false, k }),
                "-zero" | "-z" | "-zero-action" | "z" | "+0" | "-plus-zero" => Some(Kind::Discrete { zero: true, k }),
                _ => None,
            };
        }
        if lower == "dtpo-c" || lower.starts_with("dtpo-c-") || lower == "dtpoc" {
            return Some(Kind::DtpoC);
        }
        if lower == "rpo" || lower.starts_with("rpo-") {
            return Some(Kind::Rpo);
        }
        if lower == "ppo" || lower.starts_with("ppo-") {
            return Some(Kind::Ppo);
        }
        None
    }

    /// From a run's summary.json / config.json.
    fn from_files(summary: Option<&Summary>, config: Option<&Value>) -> Kind {
        let algo = summary
            .and_then(|s| s.algo.clone())
            .or_else(|| config.and_then(|c| str_key(c, "algo")))
            .or_else(|| config.and_then(|c| str_key(c, "variant")));
        match algo.as_deref() {
            Some("dtpo-c") => Kind::DtpoC,
            Some("rpo") => Kind::Rpo,
            Some("ppo") => Kind::Ppo,
            Some("dtpo") => {
                let k = config.and_then(|c| u64_key(c, "num_discrete_actions"));
                let zero = config.and_then(|c| c.get("add_zero_action")).and_then(Value::as_bool);
                match (k, zero) {
                    (Some(k), Some(zero)) => Kind::Discrete {
                        zero: zero && k % 2 == 0,
                        k: k as usize,
                    },
                    _ => Kind::Other,
                }
            }
            _ => Kind::Other,
        }
    }

    /// Whether runs of this kind learn a tree.
    pub(crate) fn is_tree(self) -> bool {
        matches!(self, Kind::Discrete { .. } | Kind::DtpoC)
    }

    /// Display name of the method.
    pub(crate) fn method(self) -> &'static str {
        match self {
            Kind::Discrete { .. } => "DTPO",
            Kind::DtpoC => "DTPO-c",
            Kind::Rpo => "RPO",
            Kind::Ppo => "PPO",
            Kind::Other => "other",
        }
    }
}

/// A run's `summary.json` as the report shows it: a [`RunSummary`] with its non-finite numbers
/// (written as `null`) as `None`.
#[derive(Clone, Debug, Default)]
pub(crate) struct Summary {
    pub algo: Option<String>,
    pub episodes: Option<u64>,
    pub mean_return: f64,
    pub sem_return: Option<f64>,
    pub returns: Vec<f64>,
    pub iterations: Option<u64>,
    pub timesteps: Option<u64>,
    pub wall_seconds: Option<f64>,
    /// `first_reach_target` (older Pendulum-v1 files: `first_reach_minus_200`): (timesteps, wall seconds).
    pub first_reach: Option<(Option<u64>, Option<f64>)>,
    pub leaves: Option<u64>,
    pub num_discrete_actions: Option<u64>,
    /// RPO/PPO: the step at which the 20-episode moving average of training returns first
    /// reached the plant's target.
    pub ma20_reach: Option<u64>,
}

fn str_key(v: &Value, key: &str) -> Option<String> {
    v.get(key).and_then(Value::as_str).map(str::to_owned)
}

pub(crate) fn u64_key(v: &Value, key: &str) -> Option<u64> {
    let x = v.get(key)?;
    x.as_u64()
        .or_else(|| x.as_f64().filter(|f| f.is_finite() && *f >= 0.0).map(|f| f as u64))
}

impl Summary {
    /// Reads summary.json through [`RunSummary`], the type both kinds of run write.
    pub(crate) fn parse(text: &str) -> Result<Summary> {
        let s = RunSummary::parse(text)?;
        if !s.mean_return.is_finite() {
            bail!("no finite \"mean_return\"");
        }
        let finite = |x: f64| x.is_finite().then_some(x);
        Ok(Summary {
            algo: Some(s.algo),
            episodes: Some(s.episodes as u64),
            mean_return: s.mean_return,
            sem_return: finite(s.sem_return),
            returns: s.returns.into_iter().filter(|x| x.is_finite()).collect(),
            iterations: Some(s.iterations as u64),
            timesteps: Some(s.timesteps),
            wall_seconds: finite(s.wall_seconds),
            first_reach: s
                .first_reach_target
                .map(|r| (Some(r.timesteps), finite(r.wall_seconds))),
            leaves: s.leaves.map(|l| l as u64),
            num_discrete_actions: s.num_discrete_actions.map(|n| n as u64),
            ma20_reach: s.first_training_ma20_reach,
        })
    }

    /// Episodes of the final evaluation (the `episodes` key, else the length of `returns`).
    pub(crate) fn episodes(&self) -> Option<u64> {
        self.episodes
            .or_else(|| (!self.returns.is_empty()).then_some(self.returns.len() as u64))
    }
}

/// One `metrics.csv` point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Point {
    pub iteration: Option<u64>,
    pub timesteps: f64,
    pub wall_seconds: f64,
    pub value: f64,
}

/// What the report reads from `metrics.csv`.
#[derive(Clone, Debug, Default)]
pub(crate) struct Metrics {
    /// Data rows read.
    pub rows: usize,
    /// Rows that could not be read.
    pub skipped: usize,
    /// Last iteration in the file.
    pub last_iteration: Option<u64>,
    /// Last timesteps in the file.
    pub last_timesteps: Option<f64>,
    /// Rows with an `eval_return`.
    pub eval: Vec<Point>,
    /// Rows with a `train_return`.
    pub train: Vec<Point>,
}

impl Metrics {
    pub(crate) fn parse(text: &str) -> Result<Metrics> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let Some(header) = lines.next() else {
            bail!("empty");
        };
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |name: &str| cols.iter().position(|c| *c == name);
        let (Some(ts), Some(wall)) = (find("timesteps"), find("wall_seconds")) else {
            bail!("header has no \"timesteps\" and \"wall_seconds\" columns: {header:?}");
        };
        let (it, eval, train) = (find("iteration"), find("eval_return"), find("train_return"));
        let mut m = Metrics::default();
        for line in lines {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let num = |i: Option<usize>| {
                i.and_then(|i| fields.get(i))
                    .and_then(|s| s.parse::<f64>().ok())
                    .filter(|x| x.is_finite())
            };
            let (Some(t), Some(w)) = (num(Some(ts)), num(Some(wall))) else {
                m.skipped += 1;
                continue;
            };
            if fields.len() != cols.len() {
                m.skipped += 1;
                continue;
            }
            m.rows += 1;
            let iteration = num(it).map(|x| x as u64);
            m.last_iteration = iteration.or(m.last_iteration);
            m.last_timesteps = Some(t);
            let point = |value| Point {
                iteration,
                timesteps: t,
                wall_seconds: w,
                value,
            };
            if let Some(v) = num(eval) {
                m.eval.push(point(v));
            }
            if let Some(v) = num(train) {
                m.train.push(point(v));
            }
        }
        Ok(m)
    }

    /// The typical number of iterations between evaluations (the median gap), if known.
    pub(crate) fn eval_every(&self) -> Option<u64> {
        let mut gaps: Vec<u64> = self
            .eval
            .windows(2)
            .filter_map(|w| w[1].iteration?.checked_sub(w[0].iteration?))
            .filter(|g| *g > 0)
            .collect();
        gaps.sort_unstable();
        gaps.get(gaps.len() / 2).copied()
    }
}

/// One `seed<N>` directory.
#[derive(Clone, Debug)]
pub(crate) struct Run {
    pub seed: u64,
    pub dir: PathBuf,
    pub summary: Option<Summary>,
    pub metrics: Option<Metrics>,
    pub config: Option<Value>,
    /// Why the run counts as incomplete or unreadable.
    pub problem: Option<String>,
}

impl Run {
    fn load(seed: u64, dir: &Path) -> Run {
        let mut problems = Vec::new();
        let summary_path = dir.join(SUMMARY);
        let summary = if summary_path.exists() {
            match std::fs::read_to_string(&summary_path)
                .map_err(anyhow::Error::from)
                .and_then(|t| Summary::parse(&t))
            {
                Ok(s) => Some(s),
                Err(e) => {
                    problems.push(format!("{SUMMARY} unreadable: {e:#}"));
                    None
                }
            }
        } else {
            problems.push(format!("no {SUMMARY} (not finished)"));
            None
        };
        let metrics = match std::fs::read_to_string(dir.join(METRICS)) {
            Ok(text) => match Metrics::parse(&text) {
                Ok(m) => Some(m),
                Err(e) => {
                    problems.push(format!("{METRICS} unreadable: {e:#}"));
                    None
                }
            },
            Err(_) => None,
        };
        let config = std::fs::read_to_string(dir.join(CONFIG))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok());
        Run {
            seed,
            dir: dir.to_path_buf(),
            summary,
            metrics,
            config,
            problem: (!problems.is_empty()).then(|| problems.join("; ")),
        }
    }

    /// The finished run's summary (`None` if incomplete).
    pub(crate) fn done(&self) -> Option<&Summary> {
        self.summary.as_ref()
    }

    pub(crate) fn tree_path(&self) -> PathBuf {
        self.dir.join(TREE)
    }

    pub(crate) fn config_u64(&self, key: &str) -> Option<u64> {
        self.config.as_ref().and_then(|c| u64_key(c, key))
    }
}

/// One `<setting>` directory.
#[derive(Clone, Debug)]
pub(crate) struct Setting {
    pub name: String,
    pub kind: Kind,
    pub runs: Vec<Run>,
}

impl Setting {
    pub(crate) fn complete(&self) -> impl Iterator<Item = (&Run, &Summary)> {
        self.runs.iter().filter_map(|r| Some((r, r.done()?)))
    }

    pub(crate) fn n_complete(&self) -> usize {
        self.complete().count()
    }

    /// The per-seed final mean returns of the finished runs.
    pub(crate) fn final_returns(&self) -> Vec<f64> {
        self.complete().map(|(_, s)| s.mean_return).collect()
    }

    /// The algorithm as recorded by the runs (else the method of the kind).
    pub(crate) fn algo(&self) -> String {
        self.runs
            .iter()
            .find_map(|r| {
                r.summary
                    .as_ref()
                    .and_then(|s| s.algo.clone())
                    .or_else(|| r.config.as_ref().and_then(|c| str_key(c, "algo")))
                    .or_else(|| r.config.as_ref().and_then(|c| str_key(c, "variant")))
            })
            .unwrap_or_else(|| self.kind.method().to_ascii_lowercase())
    }

    /// The algorithm with the number of discrete actions, e.g. `dtpo (5 actions)`.
    pub(crate) fn method_text(&self) -> String {
        let actions: std::collections::BTreeSet<u64> =
            self.complete().filter_map(|(_, s)| s.num_discrete_actions).collect();
        let list: Vec<String> = actions.iter().map(u64::to_string).collect();
        if list.is_empty() {
            self.algo()
        } else {
            format!("{} ({} actions)", self.algo(), list.join(" / "))
        }
    }

    /// Display label: the method, plus the directory name when it says more.
    pub(crate) fn label(&self) -> String {
        match self.kind {
            Kind::Discrete { zero: false, k } => format!("DTPO K = {k}"),
            Kind::Discrete { zero: true, k } => format!("DTPO K = {k} + 0"),
            Kind::Other => self.name.clone(),
            kind => {
                let m = kind.method();
                if self.name.eq_ignore_ascii_case(m) {
                    m.to_owned()
                } else {
                    format!("{m} ({})", self.name)
                }
            }
        }
    }
}

/// The whole sweep.
#[derive(Clone, Debug)]
pub(crate) struct Sweep {
    pub dir: PathBuf,
    pub settings: Vec<Setting>,
}

fn seed_of(name: &str) -> Option<u64> {
    name.strip_prefix("seed")?.parse().ok()
}

fn subdirs(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("{}: cannot read the directory", dir.display()))? {
        let entry = entry.with_context(|| format!("{}", dir.display()))?;
        let path = entry.path();
        if path.is_dir()
            && let Some(name) = entry.file_name().to_str()
        {
            out.push((name.to_owned(), path));
        }
    }
    out.sort();
    Ok(out)
}

impl Sweep {
    pub(crate) fn load(dir: &Path) -> Result<Sweep> {
        if !dir.is_dir() {
            bail!(
                "{}: not a directory (expected a sweep directory DIR/<setting>/seed<N>/)",
                dir.display()
            );
        }
        if dir.join(SUMMARY).exists() || dir.join(METRICS).exists() {
            bail!(
                "{}: this is a single run directory; pass the sweep directory that holds <setting>/seed<N>/",
                dir.display()
            );
        }
        let mut settings = Vec::new();
        for (name, path) in subdirs(dir)? {
            let mut runs: Vec<Run> = subdirs(&path)?
                .into_iter()
                .filter_map(|(n, p)| Some(Run::load(seed_of(&n)?, &p)))
                .collect();
            if runs.is_empty() {
                continue;
            }
            runs.sort_by_key(|r| r.seed);
            let kind = Kind::from_name(&name).unwrap_or_else(|| {
                runs.iter()
                    .map(|r| Kind::from_files(r.summary.as_ref(), r.config.as_ref()))
                    .find(|k| *k != Kind::Other)
                    .unwrap_or(Kind::Other)
            });
            settings.push(Setting { name, kind, runs });
        }
        if settings.is_empty() {
            bail!(
                "{}: no runs found (expected DIR/<setting>/seed<N>/ holding summary.json or metrics.csv, \
                 e.g. DIR/dtpo-c/seed1/)",
                dir.display()
            );
        }
        settings.sort_by(|a, b| (a.kind, &a.name).cmp(&(b.kind, &b.name)));
        Ok(Sweep {
            dir: dir.to_path_buf(),
            settings,
        })
    }

    pub(crate) fn of_kind(&self, pred: impl Fn(Kind) -> bool) -> Vec<&Setting> {
        self.settings.iter().filter(|s| pred(s.kind)).collect()
    }
}
