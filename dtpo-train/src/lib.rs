//! Host-side training of decision-tree policies: DTPO-c (diagonal-Gaussian leaves, any action
//! dimension) and discrete DTPO, on any plant, faithful to the reference implementation and
//! much faster.
//!
//! # Brief overview
//! The modules are layered; each imports only from the layers above it in this list (and from
//! modules of its own layer without cycles), and `tests/layering.rs` checks it:
//! - [`config`] holds every hyperparameter ([`config::TrainConfig`]) and the presets; [`rng`]
//!   the per-iteration random streams; [`error`] the typed [`Error`].
//! - [`learn`]: the sklearn-exact best-first regression tree ([`learn::cart`],
//!   [`learn::convert`]), the value network and Adam ([`learn::mlp`]), [`learn::gae`].
//! - [`sim`]: [`sim::plant::Plant`] over any dtpo-core `Env`, the tree [`sim::policy`],
//!   rollouts, start states and the one evaluation protocol ([`sim::rollout`]), the gymnasium
//!   bridge ([`sim::gym`]), the [`sim::registry`] of named plants and their presets, the
//!   firmware rig ([`sim::hil`]).
//! - [`algo`]: [`algo::dtpo::Trainer`] runs the loop one iteration at a time and checkpoints it;
//!   the [`algo::surrogate`], the leaf [`algo::polish`], the structure-keeping
//!   [`algo::refine`], the [`algo::distill`]ation of a teacher, and the neural baselines
//!   [`algo::baselines`].
//! - [`store`]: run directories ([`store::run`], [`store::baseline_run`],
//!   [`store::distill_run`]), checkpoints
//!   ([`store::checkpoint_file`]), tree.json documents ([`store::artifacts`]).
//! - With feature `cli` (on by default; the binary needs it): [`tools`] (the subcommands, the
//!   only code that prints) and [`paper`] (the paper's sweeps and report). Without it the
//!   library depends on neither clap nor a plotting or terminal crate.
//!
//! # Your own plant
//! Implement [`dtpo_core::env::Env`] for the plant, wrap it in [`sim::plant::EnvPlant`], and
//! train with a run directory: [`store::run::start_with_plant`] (or
//! [`store::run::resume_with_plant`]), then [`store::run::run_to_end`], which calls back after
//! every iteration (any `FnMut(&Trainer, &IterationMetrics)` is a [`store::run::Progress`]) and
//! writes tree.json, metrics.csv, config.json, checkpoint.bin and summary.json.
//! [`sim::registry::config_for`] gives a preset for a plant the registry does not know.
//! `dtpo_codegen::generate` compiles the tree. `examples/planar-arm` in the repository is the
//! same with two actions, as a crate of its own; this is the smallest version, a cart pushed towards the origin:
//!
//! ```
//! use dtpo_core::env::{ActionSpace, Env, Step};
//! use dtpo_core::format::{ReadOptions, read_tree_json};
//! use dtpo_train::algo::dtpo::{IterationMetrics, Trainer};
//! use dtpo_train::config::{Algo, Preset};
//! use dtpo_train::sim::{plant::EnvPlant, registry};
//! use dtpo_train::store::run;
//!
//! /// Position and velocity; a force in [-1, 1] accelerates it; 50 steps of 0.1 s.
//! #[derive(Clone, Debug, Default)]
//! struct Slider {
//!     state: [f64; 2],
//!     elapsed: u32,
//! }
//!
//! impl Env<2, 1> for Slider {
//!     type State = [f64; 2];
//!     const FEATURES: [&'static str; 2] = ["x", "v"];
//!     const ID: &'static str = "Slider-v0";
//!     const REWARD_THRESHOLD: Option<f64> = None;
//!
//!     fn observation_bounds(&self) -> ([f32; 2], [f32; 2]) {
//!         ([-f32::INFINITY; 2], [f32::INFINITY; 2])
//!     }
//!     fn action_space(&self) -> ActionSpace<[f32; 1]> {
//!         ActionSpace::Box { low: [-1.0], high: [1.0] }
//!     }
//!     fn max_episode_steps(&self) -> u32 {
//!         50
//!     }
//!     fn reset<R: rand_core::Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 2] {
//!         // x uniform in [-1, 1) from the top 53 bits, at rest
//!         let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
//!         self.reset_to([2.0 * u - 1.0, 0.0])
//!     }
//!     fn state(&self) -> [f64; 2] {
//!         self.state
//!     }
//!     fn elapsed_steps(&self) -> u32 {
//!         self.elapsed
//!     }
//!     fn restore(&mut self, state: [f64; 2], elapsed_steps: u32) {
//!         (self.state, self.elapsed) = (state, elapsed_steps);
//!     }
//!     fn observation(&self) -> [f32; 2] {
//!         self.state.map(|s| s as f32)
//!     }
//!     fn step(&mut self, action: &[f32; 1]) -> Step<2> {
//!         let force = f64::from(action[0].clamp(-1.0, 1.0));
//!         let [x, v] = self.state;
//!         let v = v + 0.1 * force;
//!         self.state = [x + 0.1 * v, v];
//!         self.elapsed += 1;
//!         Step {
//!             obs: self.observation(),
//!             reward: -self.state[0].abs(),
//!             terminated: false,
//!             truncated: self.elapsed >= 50,
//!         }
//!     }
//! }
//!
//! # fn main() -> anyhow::Result<()> {
//! let mut config = registry::config_for(Slider::ID, Preset::Default, Algo::DtpoC);
//! // A budget for a doctest; a real run keeps the preset's.
//! (config.simulation_steps, config.max_iterations, config.max_leaf_nodes) = (500, 3, 4);
//! (config.eval_interval, config.eval_episodes, config.evaluation_rollouts) = (1, 3, 5);
//!
//! let dir = tempfile::tempdir()?;
//! let trainer = run::start_with_plant(config, EnvPlant::boxed(Slider::default()), dir.path())?;
//! let mut seen = Vec::new();
//! let summary = run::run_to_end(trainer, dir.path(), &mut |_: &Trainer, m: &IterationMetrics| {
//!     seen.push((m.iteration, m.eval_return))
//! })?;
//! assert_eq!(seen.len(), 3);
//! assert!(summary.mean_return.is_finite() && summary.episodes == 5);
//!
//! // The run directory's tree, compiled to no_std Rust.
//! let bytes = std::fs::read(dir.path().join(run::TREE))?;
//! let doc = read_tree_json(&bytes, ReadOptions::default())?;
//! assert_eq!(doc.env, "Slider-v0");
//! let code = dtpo_codegen::generate(&doc, &dtpo_codegen::Options::default())?;
//! assert!(code.contains("pub fn act(obs: &[f32; OBS_DIM]) -> [f32; ACT_DIM]"));
//!
//! // A killed run continues from its checkpoint on the same plant.
//! let again = run::resume_with_plant(dir.path(), EnvPlant::boxed(Slider::default()))?;
//! assert_eq!(again.iteration(), 3);
//! # Ok(())
//! # }
//! ```

#![deny(missing_docs)]

pub mod algo;
pub mod config;
pub mod error;
pub mod learn;
#[cfg(feature = "cli")]
pub mod paper;
pub mod rng;
pub mod sim;
pub mod store;
#[cfg(feature = "cli")]
pub mod tools;

pub use error::Error;
