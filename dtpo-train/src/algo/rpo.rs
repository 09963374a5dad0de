//! The neural baselines of the paper's comparison: CleanRL's `rpo_continuous_action.py` (RPO)
//! and `ppo_continuous_action.py` (PPO) on Pendulum-v1, reimplemented ([reference notes](../../docs/reference-algorithm.md) §12).
//!
//! # Brief overview
//! - [`RpoConfig`]: the Table 5 hyperparameters ([`RpoConfig::rpo`], [`RpoConfig::ppo`]).
//! - [`RpoTrainer`]: one 2048-step iteration per [`RpoTrainer::step`], checkpoint/resume
//!   ([`RpoCheckpoint`]), and [`RpoTrainer::evaluate`], the deterministic mean-action
//!   evaluation on given start states (the protocol of `rollout::evaluate`).
//! - [`wrappers`]: gymnasium 0.29.1's wrapper stack (episode statistics, action clip,
//!   observation and reward normalization with their clips, autoreset).
//! - [`agent`]: the critic, actor mean and log-std, and the one Adam over them.
//! - [`loss`]: the clipped surrogate, the clipped value loss and their analytic gradients.
//! - [`experiment`]: a full run with the acceptance figures (first step at which the
//!   20-episode moving average of training returns reaches −200, final evaluation, speed).
//!
//! # Where this differs from CleanRL
//! - f64 for GAE, the log-probabilities, the ratio and the advantage normalization (torch uses
//!   f32); networks, actions, values and returns are f32 as in torch.
//! - Random numbers come from this crate's per-iteration streams, so runs are reproducible and
//!   resumable but do not replay torch's draws.
//! - `num_steps · num_envs` must be a multiple of `num_minibatches` (CleanRL would run a
//!   shorter last minibatch), and only `num_envs = 1` is supported (Table 5's setting).
//! - Training-episode returns are summed in f64 (gymnasium: f32).
//! - The deterministic evaluation has no CleanRL counterpart (RPO has none; PPO's optional one
//!   re-creates the wrappers with fresh statistics); here the trained statistics are frozen.
//!
//! Everything is single-threaded: the same seed gives bit-identical results on one machine.

pub mod agent;
pub mod config;
pub mod experiment;
pub mod loss;
mod trainer;
pub mod wrappers;

#[cfg(test)]
mod tests;

pub use config::{RpoConfig, Variant};
pub use experiment::{ExperimentReport, first_moving_average_at_least, run_experiment};
pub use trainer::{RpoCheckpoint, RpoIterationMetrics, RpoTrainer};
pub use wrappers::TrainingEpisode;
