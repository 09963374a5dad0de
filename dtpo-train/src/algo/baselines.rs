//! The neural baselines of the paper's comparison, on any plant: CleanRL's
//! `rpo_continuous_action.py` (RPO) and `ppo_continuous_action.py` (PPO) on box action spaces of
//! any dimension, and `ppo.py` (PPO with a categorical head) on `Discrete(n)` ones, reimplemented
//! ([reference notes](../../docs/reference-algorithm.md) §12).
//!
//! # Brief overview
//! - [`BaselineConfig`]: CleanRL's hyperparameters ([`BaselineConfig::rpo`], [`BaselineConfig::ppo`]: Table 5;
//!   [`BaselineConfig::ppo_discrete`]: `ppo.py`; [`BaselineConfig::for_plant`] picks the script's).
//! - [`BaselineTrainer`]: one iteration per [`BaselineTrainer::step`] on a `Box<dyn Plant>`
//!   ([`BaselineTrainer::new`] looks `env_id` up in the registry, [`BaselineTrainer::with_plant`] takes the
//!   caller's), checkpoint/resume ([`BaselineCheckpoint`]), and [`BaselineTrainer::evaluate`], the
//!   deterministic evaluation on given start states (the protocol of `rollout::evaluate`).
//! - [`wrappers`]: gymnasium 0.29.1's wrapper stacks (episode statistics, action clip,
//!   observation and reward normalization with their clips, autoreset).
//! - [`agent`]: the critic, the actor (a Gaussian mean with a log-std, or logits), and the one
//!   Adam over them; [`categorical`]: the categorical distribution's pieces.
//! - [`loss`]: the clipped surrogate, the clipped value loss and their analytic gradients.
//! - [`experiment`]: a full run with the acceptance figures (first step at which the
//!   20-episode moving average of training returns reaches the plant's target, final
//!   evaluation, speed).
//!
//! # Where this differs from CleanRL
//! - f64 for GAE, the log-probabilities (log-softmax included), the ratio, the entropy of the
//!   categorical head and the advantage normalization (torch uses f32); networks, actions,
//!   values and returns are f32 as in torch.
//! - Random numbers come from this crate's per-iteration streams, so runs are reproducible and
//!   resumable but do not replay torch's draws (a categorical action is drawn by inverting its
//!   CDF with one uniform number).
//! - `num_steps · num_envs` must be a multiple of `num_minibatches` (CleanRL would run a
//!   shorter last minibatch). A box plant with CleanRL's normalization runs only `num_envs = 1`
//!   (Table 5's setting): CleanRL keeps observation statistics per environment, and which of
//!   them a deterministic evaluation should freeze is not defined. Without normalization
//!   ([`Normalize::Off`]) or with SB3's shared `VecNormalize` ([`Normalize::Shared`], the zoo's
//!   presets, [`BaselinePreset::Zoo`]) a box plant runs any number too. A discrete plant runs any
//!   number (`ppo.py`: 4), stepped one after the other within a step, each with its own
//!   autoreset.
//! - Training-episode returns are summed in f64 (gymnasium: f32).
//! - The deterministic evaluation has no CleanRL counterpart (RPO has none; PPO's optional one
//!   re-creates the wrappers with fresh statistics, and samples): here a box plant's policy is
//!   the actor mean on observations normalized with the frozen training statistics (where the
//!   run normalizes), clipped to the box; a discrete plant's is the most probable action.
//!
//! Everything is single-threaded: the same seed gives bit-identical results on one machine.

pub mod agent;
pub mod categorical;
pub mod config;
pub mod experiment;
pub mod loss;
mod trainer;
pub mod wrappers;

#[cfg(test)]
pub(crate) mod plant_tests;
#[cfg(test)]
mod tests;

pub use agent::AgentOptimizer;
pub use config::{BaselineConfig, BaselinePreset, Normalize, Variant, plant_tune, zoo_tune};
pub use experiment::{ExperimentReport, first_moving_average_at_least, run_experiment};
pub use trainer::{BaselineCheckpoint, BaselineIterationMetrics, BaselineTrainer, PolicyScratch};
pub use wrappers::{EnvSnapshot, SharedNormalizer, TrainingEpisode};
