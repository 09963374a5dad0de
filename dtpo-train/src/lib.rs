//! Host-side training of decision-tree policies: DTPO-c (diagonal-Gaussian leaves, any action
//! dimension) and discrete DTPO, on any plant, faithful to the reference implementation and
//! much faster.
//!
//! # Brief overview
//! - [`algo`]: [`dtpo::Trainer`] runs the loop one iteration at a time and checkpoints it; the
//!   [`surrogate`], the leaf [`polish`], and the neural baselines [`rpo`].
//! - [`learn`]: the sklearn-exact best-first regression tree ([`cart`], [`convert`]), the value
//!   network and Adam ([`mlp`]), [`gae`].
//! - [`sim`]: [`plant::Plant`] over any dtpo-core `Env`, the [`registry`] of named plants, the
//!   tree [`policy`], rollouts and the one evaluation protocol ([`rollout`]), the firmware rig
//!   ([`hil`]).
//! - [`store`]: run directories ([`run`], [`rpo_run`]), checkpoints ([`checkpoint_file`]),
//!   tree.json documents ([`artifacts`]).
//! - [`config::TrainConfig`] holds every hyperparameter and the presets; [`rng`] the
//!   per-iteration random streams.
//! - With feature `cli` (on by default; the binary needs it): [`tools`] (the subcommands, the
//!   only code that prints) and [`paper`] (the paper's sweeps and report). Without it the
//!   library depends on neither clap nor a plotting or terminal crate.

pub mod algo;
pub mod config;
pub mod learn;
#[cfg(feature = "cli")]
pub mod paper;
pub mod rng;
pub mod sim;
pub mod store;
#[cfg(feature = "cli")]
pub mod tools;

// Each module also answers to its short name, the crate's stable paths (`dtpo_train::dtpo`,
// `dtpo_train::rollout`, …), so that callers need not know which group it sits in.
pub use algo::{dtpo, polish, rpo, surrogate};
pub use learn::{cart, convert, gae, mlp};
#[cfg(feature = "cli")]
pub use paper::{report, sweep};
pub use sim::{hil, plant, policy, registry, rollout};
pub use store::{artifacts, checkpoint_file, rpo_run, run};
#[cfg(feature = "cli")]
pub use tools::commands;
