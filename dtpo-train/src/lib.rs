//! Host-side training of decision-tree policies: DTPO-c (Gaussian leaves) and discrete DTPO on
//! Pendulum-v1, faithful to the reference implementation and much faster.
//!
//! # Brief overview
//! - [`dtpo::Trainer`] runs the loop one iteration at a time and checkpoints it;
//!   [`config::TrainConfig`] holds every hyperparameter and the presets.
//! - [`cart`]: the sklearn-exact best-first regression tree learner; [`convert`] turns its output
//!   into a dtpo-core tree.
//! - [`surrogate`]: the PPO surrogate, its per-sample gradient, the clip and the targets.
//! - [`gae`], [`mlp`] (value network and Adam), [`rollout`] (rollouts and the deterministic
//!   evaluation), [`policy`], [`rng`] (per-iteration random streams).
//! - [`run`]: a training run on disk (tree.json, metrics.csv, config.json, checkpoint).

pub mod artifacts;
pub mod cart;
pub mod checkpoint_file;
pub mod commands;
pub mod config;
pub mod convert;
pub mod dtpo;
pub mod gae;
pub mod hil;
pub mod mlp;
pub mod plant;
pub mod policy;
pub mod polish;
pub mod registry;
pub mod report;
pub mod rng;
pub mod rollout;
pub mod rpo;
pub mod rpo_run;
pub mod run;
pub mod surrogate;
pub mod sweep;
