//! A training run on disk: `tree.json` (the best tree so far, replaced atomically), `metrics.csv`
//! (one row per iteration), `config.json`, and `checkpoint.bin` (written after every iteration,
//! so a killed run loses at most the iteration in flight and `--resume` continues it exactly),
//! and at the end `summary.json` ([`RunSummary`]).
//!
//! One process at a time: [`start`] and [`resume`] lock the directory ([`crate::store::lock`]) and
//! return the trainer with the lock ([`Locked`]), which [`run_to_end`] holds until the run ends;
//! a second process is refused with [`LockError::Held`](crate::store::lock::LockError::Held),
//! naming the holder's pid. [`run_to_end_or_stop`] also ends the run after an iteration's
//! checkpoint when asked ([`StopFlag`]), and a plant that fails (the gymnasium bridge died or
//! timed out) is an error ([`PlantFailure`](crate::sim::plant::PlantFailure)), not a panic.

use crate::algo::dtpo::{Checkpoint, IterationMetrics, Trainer};
use crate::config::TrainConfig;
use crate::sim::failure::catch_plant_failure;
use crate::sim::plant::Plant;
use crate::store::artifacts::{document, write_atomic};
use crate::store::lock::{DirLock, Locked, claim_new_run_dir};
use crate::store::stop::{StopFlag, Stopped};
use crate::store::summary::{Reach, RunSummary};
use anyhow::{Context, Result, bail};
use serde_json::{Map, Value, json};
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;

/// File names inside a run directory.
pub const TREE: &str = "tree.json";
/// Per-iteration metrics.
pub const METRICS: &str = "metrics.csv";
/// The configuration.
pub const CONFIG: &str = "config.json";
/// The resumable state.
pub const CHECKPOINT: &str = crate::store::layout::TREE_CHECKPOINT;
/// Written when a run is complete: what reports and sweeps read ([`RunSummary`]).
pub const SUMMARY: &str = crate::store::summary::SUMMARY;

/// The header row of metrics.csv.
pub const HEADER: &str = "iteration,timesteps,wall_seconds,surrogate,surrogate_before,accepted,sigma,eval_return,eval_discounted,best_score,value_loss,explained_variance,train_return,grad_norm,leaves";

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v}"))
}

/// One metrics.csv row.
pub fn csv_row(m: &IterationMetrics) -> String {
    format!(
        "{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{},{}",
        m.iteration,
        m.timesteps,
        m.wall_seconds,
        m.surrogate,
        m.surrogate_before,
        u8::from(m.accepted),
        opt(m.sigma),
        opt(m.eval_return),
        opt(m.eval_discounted),
        opt(m.best_score),
        m.value_loss,
        m.explained_variance,
        opt(m.train_return),
        m.grad_norm,
        m.leaves
    )
}

/// How the loop reports progress.
pub trait Progress {
    /// Called after every iteration.
    fn iteration(&mut self, trainer: &Trainer, metrics: &IterationMetrics);
}

/// No progress output.
#[derive(Debug)]
pub struct Silent;

impl Progress for Silent {
    fn iteration(&mut self, _: &Trainer, _: &IterationMetrics) {}
}

/// Any closure is a progress callback, so that a library user reports progress their own way
/// (a log line, a channel, a plot) without a type of their own:
/// `&mut |t: &Trainer, m: &IterationMetrics| …` (with the argument types written out, since
/// `run_to_end` takes a `&mut dyn Progress`, which does not tell the closure what they are).
impl<F: FnMut(&Trainer, &IterationMetrics)> Progress for F {
    fn iteration(&mut self, trainer: &Trainer, metrics: &IterationMetrics) {
        self(trainer, metrics)
    }
}

/// The key tree.json's training metadata records a first reach under: Pendulum's −200 keeps the
/// name the paper's tables and earlier trees use (summary.json has one key for every plant).
pub(crate) fn first_reach_key(target: Option<f64>) -> &'static str {
    if target == Some(-200.0) {
        "first_reach_minus_200"
    } else {
        "first_reach_target"
    }
}

fn training_metadata(trainer: &Trainer, final_eval: Option<(usize, f64, f64)>) -> Map<String, Value> {
    let cfg = trainer.config();
    let mut m = Map::new();
    m.insert(
        "algorithm".into(),
        serde_json::to_value(cfg.algo).unwrap_or(Value::Null),
    );
    m.insert("seed".into(), json!(cfg.seed));
    m.insert(
        "hyperparameters".into(),
        serde_json::to_value(cfg).unwrap_or(Value::Null),
    );
    m.insert("iterations".into(), json!(trainer.iteration()));
    m.insert("timesteps".into(), json!(trainer.timesteps()));
    m.insert(
        "wall_seconds".into(),
        json!((trainer.wall_seconds() * 1000.0).round() / 1000.0),
    );
    if let Some(b) = trainer.best() {
        m.insert("best_iteration".into(), json!(b.iteration));
        m.insert("best_selection_score".into(), json!(b.score));
        m.insert("best_selection_return".into(), json!(b.eval_return));
    }
    if let Some((ts, secs)) = trainer.first_reach_target() {
        m.insert(
            first_reach_key(trainer.target_return()).into(),
            json!({"timesteps": ts, "wall_seconds": secs, "target_return": trainer.target_return()}),
        );
    }
    match final_eval {
        Some((episodes, mean, sem)) => {
            m.insert(
                "final_evaluation".into(),
                json!({
                    "episodes": episodes,
                    "mean_return": mean,
                    "sem_return": sem,
                    "initial_states": format!("dtpo-train eval --seed {} --episodes {episodes}", cfg.seed),
                    "seed": cfg.seed,
                }),
            );
        }
        None => {
            m.insert("in_progress".into(), json!(true));
        }
    }
    m
}

fn save_tree(dir: &Path, trainer: &Trainer, final_eval: Option<(usize, f64, f64)>) -> Result<()> {
    let (policy, samples) = trainer.best_policy();
    save_policy_tree(dir, trainer, &policy, &samples, training_metadata(trainer, final_eval))
}

fn save_policy_tree(
    dir: &Path,
    trainer: &Trainer,
    policy: &crate::sim::policy::Policy,
    samples: &[u64],
    training: Map<String, Value>,
) -> Result<()> {
    let doc = document(trainer.plant(), policy, trainer.encoding(), samples, training);
    write_atomic(&dir.join(TREE), doc.to_json().as_bytes()).with_context(|| format!("{}", dir.join(TREE).display()))
}

fn save_checkpoint(dir: &Path, trainer: &Trainer) -> Result<()> {
    let bytes = crate::store::checkpoint_file::encode(&trainer.checkpoint()).context("encoding the checkpoint")?;
    write_atomic(&dir.join(CHECKPOINT), &bytes).with_context(|| format!("{}", dir.join(CHECKPOINT).display()))
}

/// Reads a run's checkpoint.
pub fn load_checkpoint(dir: &Path) -> Result<Checkpoint> {
    let path = dir.join(CHECKPOINT);
    let bytes =
        std::fs::read(&path).with_context(|| format!("{}: cannot read (is this a run directory?)", path.display()))?;
    crate::store::checkpoint_file::decode(&bytes, &path)
}

/// The checkpoint must belong to the run whose `config.json` sits beside it: a checkpoint
/// copied in from another run would otherwise continue that run under this one's name.
fn check_config_matches(dir: &Path, config: &TrainConfig) -> Result<()> {
    let path = dir.join(CONFIG);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        // A run directory without config.json (deleted by hand) resumes from the checkpoint alone.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => bail!("{}: {e}", path.display()),
    };
    check_config_text(dir, &text, config)
}

/// [`check_config_matches`] on the text of `dir`'s config.json (`dir` only names the files in
/// the error). What the fuzz harness (`dtpo-fuzz`) drives.
#[doc(hidden)]
pub fn check_config_text(dir: &Path, text: &str, config: &TrainConfig) -> Result<()> {
    let path = dir.join(CONFIG);
    let on_disk: Value = serde_json::from_str(text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    // Read as a configuration and written back, so that a config.json of an older version (a
    // renamed key, a field added since with its default) compares by what it means.
    let on_disk = serde_json::from_value::<TrainConfig>(on_disk.clone())
        .ok()
        .and_then(|c| serde_json::to_value(c).ok())
        .unwrap_or(on_disk);
    let in_checkpoint = serde_json::to_value(config)?;
    if on_disk == in_checkpoint {
        return Ok(());
    }
    let field = match (&on_disk, &in_checkpoint) {
        (Value::Object(a), Value::Object(b)) => b
            .iter()
            .find(|(k, v)| a.get(*k) != Some(v))
            .map(|(k, _)| k.clone())
            .or_else(|| a.keys().find(|k| !b.contains_key(*k)).cloned()),
        _ => None,
    }
    .unwrap_or_default();
    bail!(
        "{}: written by another run's configuration (field \"{field}\" differs from {}); \
         resume the run it belongs to, or start this one again",
        dir.join(CHECKPOINT).display(),
        path.display()
    )
}

/// Keeps the header and the first `rows` data rows of metrics.csv (rows of an iteration that
/// the checkpoint does not cover are dropped on resume).
fn truncate_metrics(path: &Path, rows: usize) -> Result<()> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut kept: Vec<&str> = text.lines().take(rows + 1).collect();
    if kept.first() != Some(&HEADER) {
        kept = vec![HEADER];
    }
    let mut out = kept.join("\n");
    out.push('\n');
    write_atomic(path, out.as_bytes()).with_context(|| format!("{}", path.display()))
}

/// Starts a run in `dir` (which must not hold one already) on the registered plant
/// `config.env_id`.
pub fn start(config: TrainConfig, dir: &Path) -> Result<Locked<Trainer>> {
    let plant = crate::sim::registry::make(&config.env_id)?;
    start_with_plant(config, plant, dir)
}

/// [`start`] on the caller's own plant (a registered one, or any `Env` wrapped in
/// [`EnvPlant`](crate::sim::plant::EnvPlant)); `config.env_id` must be its id.
pub fn start_with_plant(config: TrainConfig, plant: Box<dyn Plant>, dir: &Path) -> Result<Locked<Trainer>> {
    let trainer = claim_new_run_dir(dir, || {
        catch_plant_failure(|| Trainer::with_plant(config, plant))?.map_err(anyhow::Error::from)
    })?;
    let cfg = serde_json::to_string_pretty(trainer.config())? + "\n";
    write_atomic(&dir.join(CONFIG), cfg.as_bytes())?;
    write_atomic(&dir.join(METRICS), format!("{HEADER}\n").as_bytes())?;
    save_checkpoint(dir, &trainer)?;
    Ok(trainer)
}

/// Reopens a run in `dir` from its checkpoint, on the registered plant its config names.
pub fn resume(dir: &Path) -> Result<Locked<Trainer>> {
    resume_on(dir, Trainer::from_checkpoint)
}

/// [`resume`] on the caller's own plant: the same checks (the checkpoint must match the
/// config.json beside it, and every size in it the config and `plant`), and a checkpoint written
/// for another plant is refused, naming both.
pub fn resume_with_plant(dir: &Path, plant: Box<dyn Plant>) -> Result<Locked<Trainer>> {
    resume_on(dir, |cp| Trainer::from_checkpoint_with_plant(cp, plant))
}

fn resume_on(
    dir: &Path,
    open: impl FnOnce(Checkpoint) -> Result<Trainer, crate::error::Error>,
) -> Result<Locked<Trainer>> {
    if !dir.join(CHECKPOINT).is_file() {
        // Not a run directory: say so (and leave no lock file in it).
        load_checkpoint(dir)?;
    }
    // The lock before the checkpoint is read: a live run's is not resumed beside it.
    let lock = DirLock::acquire(dir)?;
    let cp = load_checkpoint(dir)?;
    check_config_matches(dir, &cp.config)?;
    let rows = cp.iteration;
    let trainer =
        catch_plant_failure(|| open(cp))?.map_err(|e| anyhow::anyhow!("{}: {e}", dir.join(CHECKPOINT).display()))?;
    truncate_metrics(&dir.join(METRICS), rows)?;
    Ok(Locked::new(trainer, lock))
}

/// Runs `trainer` to the end in `dir`, then evaluates the best tree and writes the final tree.json.
/// The directory stays locked until it returns; a failed plant is an error
/// ([`PlantFailure`](crate::sim::plant::PlantFailure)), the last checkpoint intact.
pub fn run_to_end(trainer: Locked<Trainer>, dir: &Path, progress: &mut dyn Progress) -> Result<RunSummary> {
    run_to_end_or_stop(trainer, dir, progress, &StopFlag::new())
}

/// [`run_to_end`], which also ends after the first iteration whose checkpoint is written once
/// `stop` is set, with the error [`Stopped`] (the run resumes from there exactly).
pub fn run_to_end_or_stop(
    trainer: Locked<Trainer>,
    dir: &Path,
    progress: &mut dyn Progress,
    stop: &StopFlag,
) -> Result<RunSummary> {
    let (trainer, _lock) = trainer.into_parts();
    catch_plant_failure(|| run_to_end_locked(trainer, dir, progress, stop))?
}

fn run_to_end_locked(
    mut trainer: Trainer,
    dir: &Path,
    progress: &mut dyn Progress,
    stop: &StopFlag,
) -> Result<RunSummary> {
    let metrics_path = dir.join(METRICS);
    let mut metrics = OpenOptions::new()
        .append(true)
        .open(&metrics_path)
        .with_context(|| format!("{}", metrics_path.display()))?;
    while let Some(m) = trainer.step() {
        writeln!(metrics, "{}", csv_row(&m)).with_context(|| format!("{}", metrics_path.display()))?;
        if m.eval_return.is_some() {
            metrics.flush()?;
            save_tree(dir, &trainer, None)?;
        }
        save_checkpoint(dir, &trainer)?;
        progress.iteration(&trainer, &m);
        if let Some(signal) = stop.reason() {
            return Err(Stopped {
                dir: dir.to_path_buf(),
                iteration: trainer.iteration(),
                signal,
            }
            .into());
        }
    }
    metrics.flush()?;
    save_checkpoint(dir, &trainer)?;
    let episodes = trainer.config().evaluation_rollouts;
    let mut eval = trainer.final_evaluation(episodes);
    let (mut mean, mut sem) = (eval.mean_return(), eval.sem_return());
    let unpolished = mean;
    let cfg = trainer.config().clone();
    let (best, samples) = trainer.best_policy();
    if cfg.polish_episodes > 0 && matches!(best, crate::sim::policy::Policy::Continuous { .. }) {
        let (polished, report) = crate::algo::polish::polish(
            trainer.plant(),
            &best,
            trainer.encoding(),
            cfg.seed,
            cfg.polish_episodes,
            cfg.polish_rounds,
            episodes,
        )?;
        eval = crate::sim::rollout::evaluate(
            trainer.plant(),
            &polished,
            trainer.encoding(),
            &crate::sim::rollout::final_start_states(trainer.plant(), cfg.seed, episodes),
            cfg.gamma,
        );
        (mean, sem) = (eval.mean_return(), eval.sem_return());
        let mut meta = training_metadata(&trainer, Some((episodes, mean, sem)));
        meta.insert(
            "polish".into(),
            json!({
                "search_episodes": cfg.polish_episodes, "rounds": cfg.polish_rounds, "moves": report.moves,
                "search_return_before": report.search_before, "search_return_after": report.search_after,
                "final_return_before": unpolished,
            }),
        );
        save_policy_tree(dir, &trainer, &polished, &samples, meta)?;
    } else {
        save_tree(dir, &trainer, Some((episodes, mean, sem)))?;
    }
    let cfg = trainer.config();
    let summary = RunSummary {
        algo: serde_json::to_value(cfg.algo)?.as_str().unwrap_or_default().to_owned(),
        seed: cfg.seed,
        env: cfg.env_id.clone(),
        episodes,
        mean_return: mean,
        sem_return: sem,
        unpolished_mean_return: Some(unpolished),
        returns: eval.returns,
        iterations: trainer.iteration(),
        timesteps: trainer.timesteps(),
        wall_seconds: trainer.wall_seconds(),
        target_return: trainer.target_return(),
        first_reach_target: trainer.first_reach_target().map(|(timesteps, wall_seconds)| Reach {
            timesteps,
            wall_seconds,
            target_return: trainer.target_return(),
        }),
        first_training_ma20_reach: None,
        leaves: Some(trainer.best_policy().0.tree().n_leaves()),
        num_discrete_actions: match trainer.policy() {
            crate::sim::policy::Policy::Discrete { commands, .. } => Some(commands.len()),
            crate::sim::policy::Policy::Continuous { .. } => None,
        },
    };
    summary.write(dir)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Algo, Preset};
    use dtpo_core::format::{ReadOptions, read_tree_json};

    fn tiny() -> TrainConfig {
        let mut c = TrainConfig::preset(Preset::Default, Algo::DtpoC);
        c.simulation_steps = 1000;
        c.max_iterations = 8;
        c.max_leaf_nodes = 8;
        c.eval_interval = 2;
        c.eval_episodes = 3;
        c.evaluation_rollouts = 5;
        c
    }

    #[test]
    fn killed_and_resumed_run_writes_the_same_tree_json() {
        let whole = tempfile::tempdir().unwrap();
        let s1 = run_to_end(start(tiny(), whole.path()).unwrap(), whole.path(), &mut Silent).unwrap();

        // "Kill" after 3 iterations: the checkpoint on disk is all that survives.
        let part = tempfile::tempdir().unwrap();
        let mut t = start(tiny(), part.path()).unwrap();
        for _ in 0..3 {
            let m = t.step().unwrap();
            let mut f = OpenOptions::new().append(true).open(part.path().join(METRICS)).unwrap();
            writeln!(f, "{}", csv_row(&m)).unwrap();
            save_checkpoint(part.path(), &t).unwrap();
        }
        // a row of the iteration in flight, which the resume must drop
        let mut f = OpenOptions::new().append(true).open(part.path().join(METRICS)).unwrap();
        writeln!(f, "garbage").unwrap();
        drop(t);
        let s2 = run_to_end(resume(part.path()).unwrap(), part.path(), &mut Silent).unwrap();
        assert_eq!(s1.mean_return, s2.mean_return);
        let read =
            |d: &Path| read_tree_json(&std::fs::read(d.join(TREE)).unwrap(), ReadOptions { strict: true }).unwrap();
        let (a, b) = (read(whole.path()), read(part.path()));
        assert_eq!(a.tree, b.tree);
        assert_eq!(a.training["final_evaluation"], b.training["final_evaluation"]);
        let rows = |d: &Path| {
            std::fs::read_to_string(d.join(METRICS))
                .unwrap()
                .lines()
                .map(|l| {
                    l.split(',')
                        .enumerate()
                        .filter(|(i, _)| *i != 2)
                        .map(|(_, v)| v.to_owned())
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(rows(whole.path()), rows(part.path()));
        assert_eq!(rows(whole.path()).len(), 9);
    }

    #[test]
    fn a_run_resumes_only_on_the_plant_it_was_started_on() {
        use crate::sim::plant::EnvPlant;
        use dtpo_core::env::{CartPole, Pendulum};
        let dir = tempfile::tempdir().unwrap();
        start_with_plant(tiny(), EnvPlant::boxed(Pendulum::default()), dir.path()).unwrap();
        let err = resume_with_plant(dir.path(), EnvPlant::boxed(CartPole::default()))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("checkpoint.bin") && err.contains("\"Pendulum-v1\"") && err.contains("\"CartPole-v1\""),
            "{err}"
        );
        let t = resume_with_plant(dir.path(), EnvPlant::boxed(Pendulum::default())).unwrap();
        assert_eq!(t.iteration(), 0);
        // and the plant must be the config's from the start
        let other = tempfile::tempdir().unwrap();
        let fresh = other.path().join("run");
        let err = start_with_plant(tiny(), EnvPlant::boxed(CartPole::default()), &fresh).unwrap_err();
        assert!(err.to_string().contains("the config is for \"Pendulum-v1\""), "{err}");
        assert!(!fresh.exists());
    }

    #[test]
    fn a_directory_with_a_run_is_not_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        start(tiny(), dir.path()).unwrap();
        let err = start(tiny(), dir.path()).unwrap_err().to_string();
        assert!(err.contains("--resume"), "{err}");
        assert!(resume(tempfile::tempdir().unwrap().path()).is_err());
    }
}
