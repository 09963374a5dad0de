//! The paper's experiment grids as one command: every run is a `dtpo-train train` child process,
//! single-threaded and deterministic, so the results do not depend on how many run at once.
//! Finished runs (with `summary.json`) are skipped and interrupted ones resumed, so a sweep can be
//! restarted; `--print-commands` prints the grid for an external scheduler instead.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// Which grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Study {
    /// Table 3: discrete DTPO for K ∈ {2,…,10, 16, 32, 64}, plus the zero action for even K.
    Discretization,
    /// Table 4 vs Table 5: DTPO-c against RPO and PPO.
    Comparison,
    /// Every registered plant with its own best preset and tree algorithm (`<env>/seed<N>`), and
    /// beside it CleanRL's PPO (`<env>-ppo`) and, on a box, RPO (`<env>-rpo`) with their scripts'
    /// defaults; Pendulum's baselines are the comparison study's.
    ClassicControl,
    /// `--preset best` on Pendulum-v1 with each improvement switched off in turn
    /// ([`ABLATION`]); `dtpo-train report --table ablation` makes its table.
    Ablation,
    /// The gymnasium bridge: LunarLander-v3 (DTPO) and LunarLanderContinuous-v3 (DTPO-c) with
    /// their bridged presets, CartPole-v1 native and bridged (`<env>/<setting>/seed<N>`), and
    /// CleanRL's PPO and RPO through the bridge on the first seed only (hours each), evaluated
    /// every 10 iterations.
    GymBridge,
}

/// The ablation's settings: name and the flags added to `--preset best` (none: all on).
pub const ABLATION: &[(&str, &str)] = &[
    ("best", ""),
    ("no-bootstrap", "--bootstrap-truncation false"),
    ("eta-1", "--learning-rate 1"),
    ("no-critic-fix", "--value-clip 0.2 --reward-scale 1"),
    ("one-candidate", "--max-policy-updates 1"),
    ("fresh-selection", "--selection fresh"),
    ("paper-budget", "--max-iterations 2000"),
];

/// `args` followed by each `--flag value` pair of `budget` whose flag `args` does not set
/// already (a setting's own budget wins over the sweep's).
fn with_budget(mut args: Vec<String>, budget: &[String]) -> Vec<String> {
    for pair in budget.chunks(2) {
        if !args.contains(&pair[0]) {
            args.extend(pair.iter().cloned());
        }
    }
    args
}

/// Budget overrides for a reduced sweep (`None` keeps the paper's).
#[derive(Clone, Debug, Default)]
pub struct Budget {
    /// Iterations of tree runs.
    pub max_iterations: Option<usize>,
    /// Steps per iteration of tree runs.
    pub simulation_steps: Option<usize>,
    /// Episodes of every final evaluation.
    pub evaluation_rollouts: Option<usize>,
    /// Total steps of RPO/PPO runs.
    pub total_timesteps: Option<u64>,
}

/// One run of the grid.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Job {
    /// Setting name (the subdirectory), e.g. `dtpo-k4-zero`.
    pub setting: String,
    /// Seed.
    pub seed: u64,
    /// `train` arguments, without `--out`.
    pub args: Vec<String>,
}

/// Parses `1-6`, `1,3,5` or `2`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, crate::error::Error> {
    let mut seeds = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        let bad = || crate::error::Error::config("seeds", format!("{text:?}: expected e.g. 1-6 or 1,2,3"));
        if let Some((a, b)) = part.split_once('-') {
            let (a, b): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
            if a > b {
                return Err(bad());
            }
            seeds.extend(a..=b);
        } else {
            seeds.push(part.parse().map_err(|_| bad())?);
        }
    }
    Ok(seeds)
}

/// The grid of a study.
pub fn jobs(study: Study, seeds: &[u64], budget: &Budget) -> Vec<Job> {
    let mut tree_budget = Vec::new();
    if let Some(n) = budget.max_iterations {
        tree_budget.extend(["--max-iterations".to_owned(), n.to_string()]);
    }
    if let Some(n) = budget.simulation_steps {
        tree_budget.extend(["--simulation-steps".to_owned(), n.to_string()]);
    }
    if let Some(n) = budget.evaluation_rollouts {
        tree_budget.extend(["--evaluation-rollouts".to_owned(), n.to_string()]);
    }
    let mut baseline_budget = Vec::new();
    if let Some(n) = budget.total_timesteps {
        baseline_budget.extend(["--total-timesteps".to_owned(), n.to_string()]);
    }
    if let Some(n) = budget.evaluation_rollouts {
        baseline_budget.extend(["--evaluation-rollouts".to_owned(), n.to_string()]);
    }
    let strings = |v: &[&str]| v.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
    let mut settings: Vec<(String, Vec<String>)> = Vec::new();
    // Settings run on the first seed only.
    let mut first_seed_only: Vec<(String, Vec<String>)> = Vec::new();
    match study {
        Study::Discretization => {
            for k in [2usize, 3, 4, 5, 6, 7, 8, 9, 10, 16, 32, 64] {
                let base = strings(&["--preset", "paper", "--algo", "dtpo", "--actions"]);
                let mut args = base.clone();
                args.push(k.to_string());
                args.extend(tree_budget.iter().cloned());
                settings.push((format!("dtpo-k{k}"), args.clone()));
                // Table 2 starts at K = 4 (K = 2 plus zero is K = 3).
                if k % 2 == 0 && k > 2 {
                    args.push("--add-zero-action".into());
                    settings.push((format!("dtpo-k{k}-zero"), args));
                }
            }
        }
        Study::Comparison => {
            let mut c = strings(&["--preset", "paper", "--algo", "dtpo-c"]);
            c.extend(tree_budget.iter().cloned());
            settings.push(("dtpo-c".into(), c));
            for algo in ["rpo", "ppo"] {
                let mut a = strings(&["--algo", algo]);
                if let Some(n) = budget.total_timesteps {
                    a.extend(["--total-timesteps".to_owned(), n.to_string()]);
                }
                if let Some(n) = budget.evaluation_rollouts {
                    a.extend(["--evaluation-rollouts".to_owned(), n.to_string()]);
                }
                settings.push((algo.into(), a));
            }
        }
        Study::ClassicControl => {
            for plant in crate::sim::registry::registered() {
                // DTPO alone, the study's tree: not the plant's route (`tools::route`).
                let mut args = strings(&["--env", plant.id, "--route", "dtpo"]);
                args.extend(tree_budget.iter().cloned());
                settings.push((plant.id.to_owned(), args));
                if plant.id == "Pendulum-v1" {
                    continue;
                }
                let neural: &[&str] = match plant.natural_algo() {
                    crate::config::Algo::DtpoC => &["ppo", "rpo"],
                    crate::config::Algo::Dtpo => &["ppo"],
                };
                for algo in neural {
                    let mut a = strings(&["--env", plant.id, "--algo", algo]);
                    if let Some(n) = budget.total_timesteps {
                        a.extend(["--total-timesteps".to_owned(), n.to_string()]);
                    }
                    if let Some(n) = budget.evaluation_rollouts {
                        a.extend(["--evaluation-rollouts".to_owned(), n.to_string()]);
                    }
                    settings.push((format!("{}-{algo}", plant.id), a));
                }
            }
        }
        Study::Ablation => {
            for (name, flags) in ABLATION {
                let mut args = strings(&["--preset", "best"]);
                args.extend(flags.split_whitespace().map(str::to_owned));
                settings.push(((*name).to_owned(), with_budget(args, &tree_budget)));
            }
        }
        Study::GymBridge => {
            for (setting, env) in [
                ("LunarLander-v3/dtpo", "gym:LunarLander-v3"),
                ("LunarLanderContinuous-v3/dtpo-c", "gym:LunarLanderContinuous-v3"),
                ("CartPole-v1/native", "CartPole-v1"),
                ("CartPole-v1/bridge", "gym:CartPole-v1"),
            ] {
                let args = strings(&["--env", env, "--route", "dtpo"]);
                settings.push((setting.to_owned(), with_budget(args, &tree_budget)));
            }
            // ppo.py's defaults (500 k steps) on the discrete lander; 1 M steps of the
            // continuous scripts (RPO's own 8 M would take hours through the bridge).
            for (setting, env, algo, steps) in [
                ("LunarLander-v3/ppo", "gym:LunarLander-v3", "ppo", None),
                (
                    "LunarLanderContinuous-v3/ppo",
                    "gym:LunarLanderContinuous-v3",
                    "ppo",
                    Some("1000000"),
                ),
                (
                    "LunarLanderContinuous-v3/rpo",
                    "gym:LunarLanderContinuous-v3",
                    "rpo",
                    Some("1000000"),
                ),
            ] {
                let mut args = strings(&["--env", env, "--algo", algo, "--eval-interval", "10"]);
                if let Some(steps) = steps {
                    args.extend(strings(&["--total-timesteps", steps]));
                }
                first_seed_only.push((setting.to_owned(), with_budget(args, &baseline_budget)));
            }
        }
    }
    let mut out = Vec::new();
    let first = &seeds[..seeds.len().min(1)];
    let all = settings
        .into_iter()
        .map(|s| (s, seeds))
        .chain(first_seed_only.into_iter().map(|s| (s, first)));
    for ((setting, args), seeds) in all {
        for seed in seeds {
            let mut a = args.clone();
            a.extend(["--seed".to_owned(), seed.to_string(), "--quiet".to_owned()]);
            out.push(Job {
                setting: setting.clone(),
                seed: *seed,
                args: a,
            });
        }
    }
    out
}

/// Where a job's run directory is.
pub fn run_dir(root: &Path, job: &Job) -> PathBuf {
    root.join(&job.setting).join(format!("seed{}", job.seed))
}

/// The shell command of a job (for `--print-commands`).
pub fn command_line(exe: &str, root: &Path, job: &Job) -> String {
    let dir = run_dir(root, job);
    let resume = crate::store::layout::run_kind(&dir).is_some();
    if resume {
        format!("{exe} train --resume {} --quiet", dir.display())
    } else {
        format!("{exe} train {} --out {}", job.args.join(" "), dir.display())
    }
}

/// Runs every job not finished yet, `parallel` at a time. Returns (ran, skipped).
pub fn run(root: &Path, jobs: &[Job], parallel: usize) -> Result<(usize, usize)> {
    let exe = std::env::current_exe().context("locating dtpo-train")?;
    // One sweep per directory (each run's own directory is locked by its `train`).
    std::fs::create_dir_all(root).with_context(|| format!("{}: cannot create", root.display()))?;
    let _lock = crate::store::lock::DirLock::acquire(root)?;
    let pending: Vec<&Job> = jobs
        .iter()
        .filter(|j| !run_dir(root, j).join(crate::store::run::SUMMARY).exists())
        .collect();
    let skipped = jobs.len() - pending.len();
    eprintln!(
        "sweep: {} runs, {} already complete, {} to run on {} cores",
        jobs.len(),
        skipped,
        pending.len(),
        parallel
    );
    let queue = Mutex::new(pending.into_iter());
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..parallel.max(1) {
            s.spawn(|| {
                // The closure drops the lock before the run starts, so runs proceed in parallel.
                let next_job = || queue.lock().ok().and_then(|mut q| q.next());
                while let Some(job) = next_job() {
                    let dir = run_dir(root, job);
                    let mut cmd = Command::new(&exe);
                    if crate::store::layout::run_kind(&dir).is_some() {
                        cmd.args(["train", "--resume"]).arg(&dir).arg("--quiet");
                    } else {
                        cmd.arg("train").args(&job.args).arg("--out").arg(&dir);
                    }
                    let ok = cmd
                        .stdout(std::process::Stdio::null())
                        .status()
                        .is_ok_and(|s| s.success());
                    eprintln!(
                        "sweep: {} seed {} {}",
                        job.setting,
                        job.seed,
                        if ok { "done" } else { "FAILED" }
                    );
                    if !ok && let Ok(mut f) = failures.lock() {
                        f.push(format!("{} seed {}", job.setting, job.seed));
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap_or_default();
    if !failures.is_empty() {
        bail!("{} runs failed: {}", failures.len(), failures.join(", "));
    }
    Ok((jobs.len() - skipped, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_have_the_papers_settings() {
        let seeds = parse_seeds("1-6").unwrap();
        assert_eq!(seeds, [1, 2, 3, 4, 5, 6]);
        assert_eq!(parse_seeds("1,3").unwrap(), [1, 3]);
        assert!(parse_seeds("3-1").is_err() && parse_seeds("x").is_err());
        let d = jobs(Study::Discretization, &seeds, &Budget::default());
        // 12 K values + 7 even ones with the zero action, 6 seeds each
        assert_eq!(d.len(), 19 * 6);
        assert!(
            d.iter()
                .any(|j| j.setting == "dtpo-k64-zero" && j.args.contains(&"--add-zero-action".to_owned()))
        );
        assert!(!d.iter().any(|j| j.setting == "dtpo-k5-zero"));
        let c = jobs(
            Study::Comparison,
            &[1, 2, 3],
            &Budget {
                max_iterations: Some(50),
                ..Budget::default()
            },
        );
        assert_eq!(
            c.iter()
                .map(|j| j.setting.as_str())
                .collect::<std::collections::BTreeSet<_>>()
                .len(),
            3
        );
        assert!(
            c.iter()
                .filter(|j| j.setting == "dtpo-c")
                .all(|j| j.args.windows(2).any(|w| w == ["--max-iterations", "50"]))
        );
        // Every run says what it trains: the studies' trees are DTPO alone, not a plant's route.
        for study in [
            Study::Discretization,
            Study::Comparison,
            Study::ClassicControl,
            Study::Ablation,
            Study::GymBridge,
        ] {
            for j in jobs(study, &[1], &Budget::default()) {
                let named = |flag: &str| j.args.iter().any(|a| a == flag);
                assert!(named("--algo") || named("--route") || named("--preset"), "{:?}", j.args);
            }
        }
        let cc = jobs(Study::ClassicControl, &[1], &Budget::default());
        // Five tree settings, PPO on the four others, RPO on MountainCarContinuous.
        assert_eq!(cc.len(), 5 + 4 + 1);
        assert!(cc.iter().any(|j| j.setting == "MountainCarContinuous-v0-rpo"));
        assert!(
            !cc.iter()
                .any(|j| j.setting == "CartPole-v1-rpo" || j.setting == "Pendulum-v1-ppo")
        );
        assert!(
            cc.iter()
                .any(|j| j.setting == "CartPole-v1" && j.args[..2] == ["--env", "CartPole-v1"])
        );
        let ab = jobs(
            Study::Ablation,
            &[1, 2],
            &Budget {
                max_iterations: Some(9),
                ..Budget::default()
            },
        );
        assert_eq!(ab.len(), ABLATION.len() * 2);
        let paper_budget = ab.iter().find(|j| j.setting == "paper-budget").unwrap();
        assert_eq!(paper_budget.args.iter().filter(|a| *a == "--max-iterations").count(), 1);
        assert!(paper_budget.args.windows(2).any(|w| w == ["--max-iterations", "2000"]));
        assert!(
            ab.iter()
                .any(|j| j.setting == "eta-1" && j.args.windows(2).any(|w| w == ["--max-iterations", "9"]))
        );
        let gym = jobs(Study::GymBridge, &[1, 2, 3], &Budget::default());
        // Four tree settings on three seeds, three baselines on seed 1.
        assert_eq!(gym.len(), 4 * 3 + 3);
        assert!(
            gym.iter()
                .filter(|j| j.setting.ends_with("/rpo") || j.setting.ends_with("/ppo"))
                .all(|j| j.seed == 1)
        );
        assert_eq!(
            run_dir(Path::new("g"), &gym[0]),
            Path::new("g/LunarLander-v3/dtpo/seed1")
        );
        let line = command_line("dtpo-train", Path::new("sw"), &c[0]);
        assert!(
            line.starts_with("dtpo-train train --preset paper --algo dtpo-c")
                && line.ends_with("--out sw/dtpo-c/seed1")
        );
    }
}
