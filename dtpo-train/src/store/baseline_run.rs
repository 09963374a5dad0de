//! An RPO/PPO run on disk, on any plant, laid out like a tree run so that sweeps and reports
//! treat both alike: `config.json`, `metrics.csv` (one row per iteration, with a deterministic
//! evaluation on the same 50 start states every iteration), `episodes.csv` (every stochastic
//! training episode), `rpo-checkpoint.bin` (after every iteration) and, at the end,
//! `summary.json` ([`RunSummary`], the shape a tree run writes too) with the final evaluation on the
//! same start states as every tree.
//!
//! Like a tree run's ([`crate::store::run`]): the directory is locked by the value [`start`] and
//! [`resume`] return until the run ends, [`run_to_end_every_or_stop`] stops after a checkpoint
//! when asked, and a failed plant is an error.

use crate::algo::baselines::{
    BaselineCheckpoint, BaselineConfig, BaselineIterationMetrics, BaselineTrainer, first_moving_average_at_least,
};
use crate::rng::Stream;
use crate::sim::failure::catch_plant_failure;
use crate::sim::plant::Plant;
use crate::sim::registry;
use crate::sim::rollout::Evaluation;
use crate::sim::rollout::{final_start_states, start_states};
use crate::store::artifacts::write_atomic;
use crate::store::lock::{DirLock, Locked, claim_new_run_dir};
use crate::store::run::CONFIG;
use crate::store::stop::{StopFlag, Stopped};
use crate::store::summary::{Reach, RunSummary};
use anyhow::{Context, Result};
use serde_json::json;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;

/// The resumable state of an RPO/PPO run.
pub const CHECKPOINT: &str = crate::store::layout::BASELINE_CHECKPOINT;
/// The columns of `metrics.csv`.
pub const HEADER: &str = "iteration,timesteps,wall_seconds,eval_return,eval_discounted,train_return,learning_rate,pg_loss,v_loss,entropy,approx_kl,clipfrac,explained_variance,action_std";
/// Episodes of the in-training evaluation (as many as a tree run's).
pub const EVAL_EPISODES: usize = 50;

fn save_checkpoint(dir: &Path, t: &BaselineTrainer) -> Result<()> {
    let bytes = crate::store::checkpoint_file::encode(&t.checkpoint()).context("encoding the checkpoint")?;
    write_atomic(&dir.join(CHECKPOINT), &bytes).with_context(|| format!("{}", dir.join(CHECKPOINT).display()))
}

/// How a baseline run evaluates, recorded in its config.json beside the [`BaselineConfig`]
/// fields (`eval_interval`, `evaluation_rollouts`), so that `--resume` needs no flag again.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Evaluations {
    /// The in-training evaluation runs every this many iterations (and after the last).
    pub eval_interval: usize,
    /// Episodes of the final evaluation.
    pub evaluation_rollouts: usize,
}

impl Default for Evaluations {
    /// What a config.json written before they were recorded means: every iteration, 1000
    /// episodes.
    fn default() -> Self {
        Evaluations {
            eval_interval: 1,
            evaluation_rollouts: 1000,
        }
    }
}

/// Records `e` in `dir/config.json`.
pub fn record_evaluations(dir: &Path, e: Evaluations) -> Result<()> {
    let path = dir.join(CONFIG);
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}", path.display()))?;
    let mut v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
    if let Some(m) = v.as_object_mut() {
        m.insert("eval_interval".into(), json!(e.eval_interval));
        m.insert("evaluation_rollouts".into(), json!(e.evaluation_rollouts));
    }
    write_atomic(&path, (serde_json::to_string_pretty(&v)? + "\n").as_bytes())
        .with_context(|| format!("{}", path.display()))
}

/// What `dir/config.json` records ([`Evaluations::default`] for what it lacks).
pub fn recorded_evaluations(dir: &Path) -> Evaluations {
    let v: Option<serde_json::Value> = std::fs::read_to_string(dir.join(CONFIG))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let key = |k: &str| {
        v.as_ref()
            .and_then(|v| v.get(k)?.as_u64())
            .and_then(|n| usize::try_from(n).ok())
            .filter(|n| *n > 0)
    };
    let d = Evaluations::default();
    Evaluations {
        eval_interval: key("eval_interval").unwrap_or(d.eval_interval),
        evaluation_rollouts: key("evaluation_rollouts").unwrap_or(d.evaluation_rollouts),
    }
}

/// One `metrics.csv` row: iteration `m` and the in-training evaluation after it (`action_std`
/// is empty for a categorical head).
pub fn csv_row(m: &BaselineIterationMetrics, eval: &Evaluation) -> String {
    csv_row_maybe(m, Some(eval))
}

/// [`csv_row`], with the evaluation's two cells empty for an iteration that was not evaluated.
fn csv_row_maybe(m: &BaselineIterationMetrics, eval: Option<&Evaluation>) -> String {
    let (ret, disc) = eval.map_or((String::new(), String::new()), |e| {
        (e.mean_return().to_string(), e.mean_discounted().to_string())
    });
    let train = m.mean_episodic_return().map_or(String::new(), |v| v.to_string());
    let action_std = m.action_std.map_or(String::new(), |v| v.to_string());
    format!(
        "{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{}",
        m.iteration,
        m.timesteps,
        m.wall_seconds,
        ret,
        disc,
        train,
        m.learning_rate,
        m.pg_loss,
        m.v_loss,
        m.entropy,
        m.approx_kl,
        m.clipfrac,
        m.explained_variance,
        action_std
    )
}

/// Starts an RPO/PPO run in `dir` on the registered plant `config.env_id`.
pub fn start(config: BaselineConfig, dir: &Path) -> Result<Locked<BaselineTrainer>> {
    let plant = registry::make(&config.env_id)?;
    start_with_plant(config, plant, dir)
}

/// [`start`] on the caller's own plant (`config.env_id` must be its id).
pub fn start_with_plant(config: BaselineConfig, plant: Box<dyn Plant>, dir: &Path) -> Result<Locked<BaselineTrainer>> {
    let trainer = claim_new_run_dir(dir, || {
        catch_plant_failure(|| BaselineTrainer::with_plant(config, plant))?.map_err(anyhow::Error::from)
    })?;
    write_atomic(
        &dir.join(CONFIG),
        (serde_json::to_string_pretty(trainer.config())? + "\n").as_bytes(),
    )?;
    write_atomic(&dir.join("metrics.csv"), format!("{HEADER}\n").as_bytes())?;
    write_atomic(&dir.join("episodes.csv"), b"global_step,episodic_return,length\n")?;
    save_checkpoint(dir, &trainer)?;
    Ok(trainer)
}

/// Locks the run directory `dir` (refused when it holds no RPO/PPO checkpoint, leaving no lock
/// file in it).
fn lock_existing(dir: &Path) -> Result<DirLock> {
    if crate::store::layout::run_kind(dir) != Some(crate::store::layout::RunKind::Baseline) {
        read_checkpoint(dir)?;
    }
    Ok(DirLock::acquire(dir)?)
}

fn keep_lines(path: &Path, keep: impl Fn(&str) -> bool) -> Result<()> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut out: String = text
        .lines()
        .enumerate()
        .filter(|(i, l)| *i == 0 || keep(l))
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    if out.is_empty() {
        out.push('\n');
    }
    write_atomic(path, out.as_bytes()).with_context(|| format!("{}", path.display()))
}

fn read_checkpoint(dir: &Path) -> Result<BaselineCheckpoint> {
    let path = dir.join(CHECKPOINT);
    let bytes = std::fs::read(&path).with_context(|| format!("{}", path.display()))?;
    decode_checkpoint(&bytes, &path)
}

/// An RPO/PPO checkpoint file's bytes (`path` only names it in the errors): this build's
/// format, or format 4, written before the configuration had `normalize` (so CleanRL's
/// normalization, [`crate::algo::baselines::Normalize::Script`], and no shared statistics).
pub fn decode_checkpoint(bytes: &[u8], path: &Path) -> Result<BaselineCheckpoint> {
    use crate::store::checkpoint_file::{BEFORE_NORMALIZATION, READS, decode_body, split};
    match split(bytes, path, &READS)? {
        (BEFORE_NORMALIZATION, body) => decode_body::<legacy::CheckpointV4>(body, path).map(Into::into),
        (_, body) => decode_body(body, path),
    }
}

/// Reopens an RPO/PPO run on the registered plant its config names; rows after the checkpoint
/// are dropped.
pub fn resume(dir: &Path) -> Result<Locked<BaselineTrainer>> {
    let lock = lock_existing(dir)?;
    let cp = read_checkpoint(dir)?;
    let trainer = catch_plant_failure(|| BaselineTrainer::from_checkpoint(cp))?
        .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    Ok(Locked::new(drop_rows_after_checkpoint(dir, trainer)?, lock))
}

/// [`resume`] on the caller's own plant.
pub fn resume_with_plant(dir: &Path, plant: Box<dyn Plant>) -> Result<Locked<BaselineTrainer>> {
    let lock = lock_existing(dir)?;
    let cp = read_checkpoint(dir)?;
    let trainer = catch_plant_failure(|| BaselineTrainer::from_checkpoint_with_plant(cp, plant))?
        .map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    Ok(Locked::new(drop_rows_after_checkpoint(dir, trainer)?, lock))
}

/// Rows written after the checkpoint (by a run stopped before its next checkpoint) would be
/// written again by the resumed run.
fn drop_rows_after_checkpoint(dir: &Path, trainer: BaselineTrainer) -> Result<BaselineTrainer> {
    let (iters, steps) = (trainer.iteration(), trainer.timesteps());
    keep_lines(&dir.join("metrics.csv"), |l| {
        l.split(',')
            .next()
            .and_then(|v| v.parse::<usize>().ok())
            .is_some_and(|i| i <= iters)
    })?;
    keep_lines(&dir.join("episodes.csv"), |l| {
        l.split(',')
            .next()
            .and_then(|v| v.parse::<u64>().ok())
            .is_some_and(|s| s <= steps)
    })?;
    Ok(trainer)
}

/// Runs to the end, evaluating every iteration on the fixed start states, then the final
/// evaluation on `evaluation_rollouts` of the final stream (the same start states as every
/// tree of the seed). The first reach is of the plant's target return
/// ([`registry::target_return`]). Returns what it writes to summary.json.
pub fn run_to_end(
    trainer: Locked<BaselineTrainer>,
    dir: &Path,
    evaluation_rollouts: usize,
    progress: &mut dyn FnMut(&BaselineTrainer, Option<f64>),
) -> Result<RunSummary> {
    run_to_end_every(trainer, dir, evaluation_rollouts, 1, progress)
}

/// [`run_to_end`] evaluating on the fixed start states only every `eval_interval` iterations
/// (and after the last): through the gymnasium bridge 50 LunarLander episodes after every one of
/// `ppo.py`'s 976 iterations would take far longer than the training. The other rows leave the
/// evaluation's cells empty; which iterations are evaluated depends only on their number, so a
/// resumed run writes the same rows.
pub fn run_to_end_every(
    trainer: Locked<BaselineTrainer>,
    dir: &Path,
    evaluation_rollouts: usize,
    eval_interval: usize,
    progress: &mut dyn FnMut(&BaselineTrainer, Option<f64>),
) -> Result<RunSummary> {
    run_to_end_every_or_stop(
        trainer,
        dir,
        evaluation_rollouts,
        eval_interval,
        progress,
        &StopFlag::new(),
    )
}

/// [`run_to_end_every`], which also ends after the first iteration whose checkpoint is written
/// once `stop` is set, with the error [`Stopped`] (the run resumes from there exactly).
pub fn run_to_end_every_or_stop(
    trainer: Locked<BaselineTrainer>,
    dir: &Path,
    evaluation_rollouts: usize,
    eval_interval: usize,
    progress: &mut dyn FnMut(&BaselineTrainer, Option<f64>),
    stop: &StopFlag,
) -> Result<RunSummary> {
    let (trainer, _lock) = trainer.into_parts();
    catch_plant_failure(|| run_locked(trainer, dir, evaluation_rollouts, eval_interval, progress, stop))?
}

fn run_locked(
    mut trainer: BaselineTrainer,
    dir: &Path,
    evaluation_rollouts: usize,
    eval_interval: usize,
    progress: &mut dyn FnMut(&BaselineTrainer, Option<f64>),
    stop: &StopFlag,
) -> Result<RunSummary> {
    let seed = trainer.config().seed;
    let gamma = trainer.config().gamma;
    let target = trainer.target_return();
    let selection = start_states(trainer.plant(), seed, Stream::Selection, EVAL_EPISODES);
    let mut metrics = OpenOptions::new().append(true).open(dir.join("metrics.csv"))?;
    let mut episodes = OpenOptions::new().append(true).open(dir.join("episodes.csv"))?;
    let eval_interval = eval_interval.max(1);
    while let Some(m) = trainer.step() {
        let eval =
            (m.iteration % eval_interval == 0 || trainer.finished()).then(|| trainer.evaluate(&selection, gamma));
        writeln!(metrics, "{}", csv_row_maybe(&m, eval.as_ref()))?;
        for e in &m.episodes {
            writeln!(episodes, "{},{},{}", e.global_step, e.episodic_return, e.length)?;
        }
        metrics.flush()?;
        episodes.flush()?;
        save_checkpoint(dir, &trainer)?;
        progress(&trainer, eval.as_ref().map(Evaluation::mean_return));
        if let Some(signal) = stop.reason() {
            return Err(Stopped {
                dir: dir.to_path_buf(),
                iteration: trainer.iteration(),
                signal,
            }
            .into());
        }
    }
    // The first reach of the target from the files (so that a resumed run reports the same).
    let text = std::fs::read_to_string(dir.join("metrics.csv"))?;
    let first_reach: Option<(u64, f64)> = target.and_then(|target| {
        text.lines().skip(1).find_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let ret: f64 = v.get(3)?.parse().ok()?;
            (ret >= target).then(|| Some((v.get(1)?.parse().ok()?, v.get(2)?.parse().ok()?)))?
        })
    });
    let eps_text = std::fs::read_to_string(dir.join("episodes.csv"))?;
    let eps: Vec<crate::algo::baselines::TrainingEpisode> = eps_text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            Some(crate::algo::baselines::TrainingEpisode {
                global_step: v.first()?.parse().ok()?,
                episodic_return: v.get(1)?.parse().ok()?,
                length: v.get(2)?.parse().ok()?,
            })
        })
        .collect();
    let ma = target.and_then(|target| first_moving_average_at_least(&eps, 20, target));
    let final_eval = trainer.evaluate(&final_start_states(trainer.plant(), seed, evaluation_rollouts), gamma);
    let summary = RunSummary {
        algo: match trainer.config().variant {
            crate::algo::baselines::Variant::Rpo => "rpo",
            crate::algo::baselines::Variant::Ppo => "ppo",
        }
        .to_owned(),
        seed,
        env: trainer.config().env_id.clone(),
        episodes: evaluation_rollouts,
        mean_return: final_eval.mean_return(),
        sem_return: final_eval.sem_return(),
        unpolished_mean_return: None,
        returns: final_eval.returns,
        iterations: trainer.iteration(),
        timesteps: trainer.timesteps(),
        wall_seconds: trainer.wall_seconds(),
        target_return: target,
        first_reach_target: first_reach.map(|(timesteps, wall_seconds)| Reach {
            timesteps,
            wall_seconds,
            target_return: target,
        }),
        first_training_ma20_reach: ma,
        leaves: None,
        num_discrete_actions: None,
    };
    summary.write(dir)?;
    Ok(summary)
}

mod legacy;
#[cfg(test)]
mod tests;
