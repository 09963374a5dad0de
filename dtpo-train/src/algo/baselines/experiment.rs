//! The acceptance experiment: a full run, the step at which the moving average of training
//! returns first reaches the plant's target (−200 on Pendulum, gymnasium's threshold elsewhere:
//! `registry::target_return`), and the final deterministic evaluation.

use serde::Serialize;

use super::config::{BaselineConfig, Variant};
use super::trainer::{BaselineIterationMetrics, BaselineTrainer};
use super::wrappers::TrainingEpisode;
use crate::error::Error;
use crate::sim::rollout::final_start_states;

/// Episodes in the moving average of the acceptance criterion.
pub const MOVING_AVERAGE_WINDOW: usize = 20;

/// The `global_step` of the first episode at which the mean of the last `window` episodic
/// returns is `≥ threshold` (`None` if never, or with fewer than `window` episodes).
pub fn first_moving_average_at_least(episodes: &[TrainingEpisode], window: usize, threshold: f64) -> Option<u64> {
    if window == 0 {
        return None;
    }
    let mut sum = 0.0;
    for (i, e) in episodes.iter().enumerate() {
        sum += e.episodic_return;
        if i >= window {
            sum -= episodes[i - window].episodic_return;
        }
        if i + 1 >= window && sum / window as f64 >= threshold {
            return Some(e.global_step);
        }
    }
    None
}

/// The figures of one run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExperimentReport {
    /// RPO or PPO.
    pub variant: Variant,
    /// Seed.
    pub seed: u64,
    /// Steps trained.
    pub total_timesteps: u64,
    /// Training episodes that ended.
    pub episodes: usize,
    /// The plant's target return (`None`: it has none, and nothing is reached).
    pub target_return: Option<f64>,
    /// `global_step` at which the 20-episode moving average first reached the target.
    pub first_reach_target: Option<u64>,
    /// The 20-episode moving average at the end of training.
    pub final_moving_average: Option<f64>,
    /// Mean undiscounted return of the deterministic evaluation on `final_start_states(seed, n)`.
    pub eval_mean: f64,
    /// Its standard error.
    pub eval_sem: f64,
    /// Episodes evaluated.
    pub eval_episodes: usize,
    /// Training wall seconds.
    pub train_seconds: f64,
    /// Training wall seconds per 100 000 environment steps.
    pub seconds_per_100k_steps: f64,
    /// Evaluation wall seconds.
    pub eval_seconds: f64,
}

/// Trains `config` to the end (calling `progress` after every iteration), then evaluates the
/// deterministic policy on `eval_episodes` final start states of the run's seed.
pub fn run_experiment(
    config: BaselineConfig,
    eval_episodes: usize,
    progress: &mut dyn FnMut(&BaselineIterationMetrics),
) -> Result<ExperimentReport, Error> {
    let mut trainer = BaselineTrainer::new(config)?;
    let mut episodes = Vec::new();
    while let Some(m) = trainer.step() {
        progress(&m);
        episodes.extend_from_slice(&m.episodes);
    }
    let train_seconds = trainer.wall_seconds();
    let clock = std::time::Instant::now();
    let cfg = trainer.config();
    let eval = trainer.evaluate(&final_start_states(trainer.plant(), cfg.seed, eval_episodes), cfg.gamma);
    let eval_seconds = clock.elapsed().as_secs_f64();
    let tail = episodes.len().saturating_sub(MOVING_AVERAGE_WINDOW);
    let final_moving_average = (episodes.len() >= MOVING_AVERAGE_WINDOW)
        .then(|| episodes[tail..].iter().map(|e| e.episodic_return).sum::<f64>() / MOVING_AVERAGE_WINDOW as f64);
    Ok(ExperimentReport {
        variant: cfg.variant,
        seed: cfg.seed,
        total_timesteps: trainer.timesteps(),
        episodes: episodes.len(),
        target_return: trainer.target_return(),
        first_reach_target: trainer
            .target_return()
            .and_then(|target| first_moving_average_at_least(&episodes, MOVING_AVERAGE_WINDOW, target)),
        final_moving_average,
        eval_mean: eval.mean_return(),
        eval_sem: eval.sem_return(),
        eval_episodes,
        train_seconds,
        seconds_per_100k_steps: train_seconds / trainer.timesteps().max(1) as f64 * 100_000.0,
        eval_seconds,
    })
}

#[cfg(test)]
mod acceptance {
    //! `cargo test --release -p dtpo-train rpo::experiment -- --ignored --nocapture --test-threads=1`

    use super::*;

    fn run(config: BaselineConfig) -> ExperimentReport {
        let mut last_print = 0;
        let report = run_experiment(config, 1000, &mut |m| {
            if m.timesteps >= last_print + 50_000 {
                last_print = m.timesteps;
                eprintln!(
                    "  step {:>8}  return {:>9.1}  std {:.3}  v_loss {:.4}  ev {:.3}",
                    m.timesteps,
                    m.mean_episodic_return().unwrap_or(f64::NAN),
                    m.action_std.unwrap_or(f64::NAN),
                    m.v_loss,
                    m.explained_variance
                );
            }
        })
        .unwrap();
        println!("{}", serde_json::to_string(&report).unwrap());
        report
    }

    /// Table 5 RPO, learning rate annealed over 1 M steps, seeds 1–3: the 20-episode moving
    /// average reaches −200 within 500 000 steps.
    #[test]
    #[ignore = "long: about a minute per seed in release"]
    fn rpo_reaches_minus_200_within_500k_steps() {
        for seed in 1..=3 {
            let report = run(BaselineConfig {
                total_timesteps: 1_000_000,
                seed,
                ..BaselineConfig::rpo()
            });
            assert!(
                report.first_reach_target.is_some_and(|s| s <= 500_000),
                "seed {seed}: {report:?}"
            );
        }
    }

    /// Table 5 PPO (1 M steps), seed 1; reported, not asserted (CleanRL's PPO does poorly here).
    #[test]
    #[ignore = "long: about a minute in release"]
    fn ppo_seed_1() {
        run(BaselineConfig::ppo());
    }
}
