//! An RPO/PPO run on disk, laid out like a tree run so that sweeps and reports treat both alike:
//! `config.json`, `metrics.csv` (one row per 2048-step iteration, with a deterministic
//! evaluation on the same 50 start states every iteration), `episodes.csv` (every stochastic
//! training episode), `rpo-checkpoint.bin` (after every iteration) and, at the end,
//! `summary.json` with the final evaluation on the same start states as every tree.

use crate::artifacts::write_atomic;
use crate::dtpo::{final_start_states, start_states};
use crate::rng::Stream;
use crate::rpo::{RpoCheckpoint, RpoConfig, RpoTrainer, first_moving_average_at_least};
use crate::run::{CONFIG, SUMMARY};
use anyhow::{Context, Result, bail};
use serde_json::json;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;

/// The resumable state of an RPO/PPO run.
pub const CHECKPOINT: &str = "rpo-checkpoint.bin";
const HEADER: &str = "iteration,timesteps,wall_seconds,eval_return,eval_discounted,train_return,learning_rate,pg_loss,v_loss,entropy,approx_kl,clipfrac,explained_variance,action_std";
/// Episodes of the in-training evaluation (as many as a tree run's).
pub const EVAL_EPISODES: usize = 50;

/// True when `dir` holds an RPO/PPO run.
pub fn is_rpo_run(dir: &Path) -> bool {
    dir.join(CHECKPOINT).exists()
}

fn save_checkpoint(dir: &Path, t: &RpoTrainer) -> Result<()> {
    let bytes = crate::checkpoint_file::encode(&t.checkpoint()).context("encoding the checkpoint")?;
    write_atomic(&dir.join(CHECKPOINT), &bytes).with_context(|| format!("{}", dir.join(CHECKPOINT).display()))
}

/// Starts an RPO/PPO run in `dir`.
pub fn start(config: RpoConfig, dir: &Path) -> Result<RpoTrainer> {
    if is_rpo_run(dir) || dir.join(crate::run::CHECKPOINT).exists() {
        bail!(
            "{}: already holds a run; continue it with --resume {0}, or choose another --out",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let trainer = RpoTrainer::new(config).map_err(anyhow::Error::msg)?;
    write_atomic(
        &dir.join(CONFIG),
        (serde_json::to_string_pretty(trainer.config())? + "\n").as_bytes(),
    )?;
    write_atomic(&dir.join("metrics.csv"), format!("{HEADER}\n").as_bytes())?;
    write_atomic(&dir.join("episodes.csv"), b"global_step,episodic_return,length\n")?;
    save_checkpoint(dir, &trainer)?;
    Ok(trainer)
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

/// Reopens an RPO/PPO run; rows after the checkpoint are dropped.
pub fn resume(dir: &Path) -> Result<RpoTrainer> {
    let path = dir.join(CHECKPOINT);
    let bytes = std::fs::read(&path).with_context(|| format!("{}", path.display()))?;
    let cp: RpoCheckpoint = crate::checkpoint_file::decode(&bytes, &path)?;
    let trainer = RpoTrainer::from_checkpoint(cp).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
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
/// evaluation on `evaluation_rollouts` of the final stream. Returns the summary JSON.
pub fn run_to_end(
    mut trainer: RpoTrainer,
    dir: &Path,
    evaluation_rollouts: usize,
    progress: &mut dyn FnMut(&RpoTrainer, Option<f64>),
) -> Result<serde_json::Value> {
    let seed = trainer.config().seed;
    let gamma = trainer.config().gamma;
    let selection = start_states(trainer.plant().as_ref(), seed, Stream::Selection, EVAL_EPISODES);
    let mut metrics = OpenOptions::new().append(true).open(dir.join("metrics.csv"))?;
    let mut episodes = OpenOptions::new().append(true).open(dir.join("episodes.csv"))?;
    let mut first_reach: Option<(u64, f64)> = None;
    while let Some(m) = trainer.step() {
        let eval = trainer.evaluate(&selection, gamma);
        let ret = eval.mean_return();
        if ret >= -200.0 && first_reach.is_none() {
            first_reach = Some((m.timesteps, m.wall_seconds));
        }
        let train = m.mean_episodic_return().map_or(String::new(), |v| v.to_string());
        writeln!(
            metrics,
            "{},{},{:.3},{},{},{},{},{},{},{},{},{},{},{}",
            m.iteration,
            m.timesteps,
            m.wall_seconds,
            ret,
            eval.mean_discounted(),
            train,
            m.learning_rate,
            m.pg_loss,
            m.v_loss,
            m.entropy,
            m.approx_kl,
            m.clipfrac,
            m.explained_variance,
            m.action_std
        )?;
        for e in &m.episodes {
            writeln!(episodes, "{},{},{}", e.global_step, e.episodic_return, e.length)?;
        }
        metrics.flush()?;
        episodes.flush()?;
        save_checkpoint(dir, &trainer)?;
        progress(&trainer, Some(ret));
    }
    // First reach of −200 from the files (so that a resumed run reports the same).
    let text = std::fs::read_to_string(dir.join("metrics.csv"))?;
    first_reach = text.lines().skip(1).find_map(|l| {
        let v: Vec<&str> = l.split(',').collect();
        let ret: f64 = v.get(3)?.parse().ok()?;
        (ret >= -200.0).then(|| Some((v.get(1)?.parse().ok()?, v.get(2)?.parse().ok()?)))?
    });
    let eps_text = std::fs::read_to_string(dir.join("episodes.csv"))?;
    let eps: Vec<crate::rpo::TrainingEpisode> = eps_text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            Some(crate::rpo::TrainingEpisode {
                global_step: v.first()?.parse().ok()?,
                episodic_return: v.get(1)?.parse().ok()?,
                length: v.get(2)?.parse().ok()?,
            })
        })
        .collect();
    let ma = first_moving_average_at_least(&eps, 20, -200.0);
    let final_eval = trainer.evaluate(
        &final_start_states(trainer.plant().as_ref(), seed, evaluation_rollouts),
        gamma,
    );
    let summary = json!({
        "algo": match trainer.config().variant { crate::rpo::Variant::Rpo => "rpo", crate::rpo::Variant::Ppo => "ppo" },
        "seed": seed,
        "episodes": evaluation_rollouts,
        "mean_return": final_eval.mean_return(),
        "sem_return": final_eval.sem_return(),
        "returns": final_eval.returns,
        "iterations": trainer.iteration(),
        "timesteps": trainer.timesteps(),
        "wall_seconds": trainer.wall_seconds(),
        "first_reach_minus_200": first_reach.map(|(t, s): (u64, f64)| json!({"timesteps": t, "wall_seconds": s})),
        "first_training_ma20_reach_minus_200": ma,
        "leaves": null,
        "num_discrete_actions": null,
    });
    write_atomic(
        &dir.join(SUMMARY),
        (serde_json::to_string_pretty(&summary)? + "\n").as_bytes(),
    )?;
    Ok(summary)
}
