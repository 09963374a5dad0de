//! The DTPO / DTPO-c training loop ([reference notes](../../docs/reference-algorithm.md) §2–§7), one iteration at a time.
//!
//! Order of operations per iteration `t` (reference notes §13, pitfall 11): rollout with the current tree →
//! `V_old` → GAE → value targets `R = A + V_old` → advantage normalization → early-stop check →
//! value update → old outputs and log-probabilities from the current tree → tree update
//! (gradient, clip, targets, refit from scratch, acceptance) → every `eval_interval` iterations,
//! deterministic evaluation of the post-update tree and best-tree selection.

use crate::algo::surrogate::{self, sigma_schedule_from};
use crate::config::{Algo, ObsEncodingConfig, Selection, SigmaMode, TrainConfig};
use crate::error::Error;
use crate::learn::cart::{CartParams, CartWorkspace};
use crate::learn::convert::to_tree;
use crate::learn::gae;
use crate::learn::mlp::{Adam, Mlp, ValueArch, ValueFunction, explained_variance};
use crate::rng::{Stream, stream};
use crate::sim::plant::{Plant, PlantState};
use crate::sim::policy::Policy;
use crate::sim::registry;
use crate::sim::rollout::{self, EnvSlot, Evaluation, final_start_states, start_states};
use dtpo_core::env::ActionSpace;
use dtpo_core::env::DiscreteActions;
use dtpo_core::fixed::FixedPoint;
use dtpo_core::tree::{Leaf, LeafKind, Node, OwnedTree};
use rand_core::Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A tree as stored in a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredTree {
    /// Preorder nodes.
    pub nodes: Vec<Node>,
    /// Leaf table.
    pub params: Vec<f32>,
    /// Training samples per node from the fit that made it (empty for the initial tree).
    pub samples: Vec<u64>,
}

impl StoredTree {
    fn from_tree(tree: &OwnedTree, samples: &[u64]) -> Self {
        StoredTree {
            nodes: tree.nodes().to_vec(),
            params: tree.params().to_vec(),
            samples: samples.to_vec(),
        }
    }

    fn to_tree(&self, obs_dim: usize, kind: LeafKind) -> Result<OwnedTree, Error> {
        OwnedTree::new(obs_dim, kind, self.nodes.clone(), self.params.clone())
            .map_err(|e| Error::Checkpoint(e.to_string()))
    }

    /// The per-node sample counts are absent (the initial tree) or one per node.
    fn check_samples(&self) -> Result<(), Error> {
        if self.samples.is_empty() || self.samples.len() == self.nodes.len() {
            Ok(())
        } else {
            Err(Error::Checkpoint(format!(
                "{} sample counts for {} nodes",
                self.samples.len(),
                self.nodes.len()
            )))
        }
    }
}

/// The best tree found so far and how it scored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestTree {
    /// The tree.
    pub tree: StoredTree,
    /// Selection score (higher is better).
    pub score: f64,
    /// Mean undiscounted return of that evaluation.
    pub eval_return: f64,
    /// Iteration that produced it.
    pub iteration: usize,
    /// Environment steps taken when it was found.
    pub timesteps: u64,
}

/// Everything needed to continue a run exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The run's configuration.
    pub config: TrainConfig,
    /// Iterations completed.
    pub iteration: usize,
    /// Environment steps taken in training rollouts.
    pub timesteps: u64,
    /// Training wall time so far.
    pub wall_seconds: f64,
    /// The current tree.
    pub tree: StoredTree,
    /// The best tree.
    pub best: Option<BestTree>,
    /// Rollout environments.
    pub slots: Vec<EnvSlot>,
    /// Value network layer sizes.
    pub value_sizes: Vec<usize>,
    /// Value network parameters.
    pub value_params: Vec<f32>,
    /// Value optimizer.
    pub value_adam: Adam,
    /// Running mean of the early-stop entropy.
    pub averaged_entropy: f64,
    /// The entropy early stop fired.
    pub stopped_early: bool,
    /// First evaluation with a mean return at or above the plant's target: (timesteps, wall seconds).
    pub first_reach_target: Option<(u64, f64)>,
}

/// One row of `metrics.csv`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct IterationMetrics {
    /// Iteration index.
    pub iteration: usize,
    /// Environment steps so far.
    pub timesteps: u64,
    /// Wall seconds so far.
    pub wall_seconds: f64,
    /// Surrogate of the kept tree.
    pub surrogate: f64,
    /// Surrogate of the tree before the update.
    pub surrogate_before: f64,
    /// The candidate was accepted.
    pub accepted: bool,
    /// σ of the kept tree's leaves (DTPO-c).
    pub sigma: Option<f64>,
    /// Mean undiscounted return of the evaluation, when evaluated.
    pub eval_return: Option<f64>,
    /// Mean discounted return of the evaluation, when evaluated.
    pub eval_discounted: Option<f64>,
    /// Best selection score so far.
    pub best_score: Option<f64>,
    /// Mean value loss of the update.
    pub value_loss: f64,
    /// Explained variance of `V_old` for the returns.
    pub explained_variance: f64,
    /// Mean return of the stochastic training episodes that ended in this batch.
    pub train_return: Option<f64>,
    /// Norm of the gradient matrix before clipping.
    pub grad_norm: f64,
    /// Leaves of the kept tree.
    pub leaves: usize,
}

/// Seconds spent in each phase (for the speed benchmark).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Rollouts.
    pub rollout: f64,
    /// Value function (prediction and update).
    pub value: f64,
    /// Gradient, targets and tree fitting.
    pub tree: f64,
    /// Deterministic evaluation.
    pub eval: f64,
}

/// A training run in progress.
#[derive(Debug)]
pub struct Trainer {
    config: TrainConfig,
    plant: Box<dyn Plant>,
    target_return: Option<f64>,
    policy: Policy,
    encoding: Option<FixedPoint>,
    value: ValueFunction,
    slots: Vec<EnvSlot>,
    iteration: usize,
    timesteps: u64,
    wall_offset: f64,
    started: Instant,
    samples: Vec<u64>,
    best: Option<BestTree>,
    averaged_entropy: f64,
    stopped_early: bool,
    first_reach_target: Option<(u64, f64)>,
    selection_starts: Vec<PlantState>,
    cart: CartWorkspace,
    /// Time per phase, summed over the iterations run by this process.
    pub times: PhaseTimes,
}

/// The config names the plant it is run on (so that a checkpoint or tree.json says which).
fn check_plant(config: &TrainConfig, plant: &dyn Plant) -> Result<(), Error> {
    if config.env_id == plant.id() {
        Ok(())
    } else {
        Err(Error::Plant(format!(
            "the config is for {:?}, the plant is {:?}",
            config.env_id,
            plant.id()
        )))
    }
}

/// The critic a config asks for.
fn value_arch(config: &TrainConfig) -> ValueArch {
    if config.use_linear_value_function {
        ValueArch::Linear
    } else {
        ValueArch::dtpo()
    }
}

/// The command table of a discrete run: the plant's own actions `[i]` when it is discrete, or
/// K evenly spaced values over a one-dimensional box (the paper's discretization study).
pub fn commands(config: &TrainConfig, plant: &dyn Plant) -> Result<Vec<Vec<f32>>, Error> {
    match plant.action_space() {
        ActionSpace::Discrete(n) => Ok((0..n).map(|i| vec![i as f32]).collect()),
        ActionSpace::Box { low, high } if low.len() == 1 => {
            DiscreteActions::evenly_spaced(low[0], high[0], config.num_discrete_actions, config.add_zero_action)
                .map(|t| t.commands().iter().map(|c| c.to_vec()).collect())
                .map_err(|e| {
                    Error::config(
                        "num_discrete_actions",
                        format!("({}): {e}", config.num_discrete_actions),
                    )
                })
        }
        ActionSpace::Box { low, .. } => Err(Error::Plant(format!(
            "--algo dtpo discretizes a one-dimensional action; {} has {} dimensions (use --algo dtpo-c)",
            plant.id(),
            low.len()
        ))),
    }
}

/// The policy a run starts from: the reference's single leaf.
fn initial_policy(config: &TrainConfig, plant: &dyn Plant) -> Result<Policy, Error> {
    match (config.algo, plant.action_space()) {
        (Algo::DtpoC, ActionSpace::Box { low, high }) => Ok(Policy::initial_continuous(plant.obs_dim(), low, high)),
        (Algo::DtpoC, ActionSpace::Discrete(n)) => Err(Error::Plant(format!(
            "--algo dtpo-c needs continuous actions; {} has {n} discrete actions (use --algo dtpo)",
            plant.id()
        ))),
        (Algo::Dtpo, _) => Ok(Policy::initial_discrete(plant.obs_dim(), commands(config, plant)?)),
    }
}

/// The observation encoding as dtpo-core's fixed-point format.
pub fn encoding_of(config: &TrainConfig) -> Option<FixedPoint> {
    match config.obs_encoding {
        ObsEncodingConfig::F32 => None,
        ObsEncodingConfig::Fixed(bits) => FixedPoint::new(bits),
    }
}

impl Trainer {
    /// A new run on the registered plant `config.env_id`.
    pub fn new(config: TrainConfig) -> Result<Self, Error> {
        let plant = registry::make(&config.env_id)?;
        Self::with_plant(config, plant)
    }

    /// A new run on `plant` (a registered one, or the caller's own); `config.env_id` must be
    /// its id.
    pub fn with_plant(config: TrainConfig, plant: Box<dyn Plant>) -> Result<Self, Error> {
        config.validate()?;
        check_plant(&config, plant.as_ref())?;
        let policy = initial_policy(&config, plant.as_ref())?;
        let mut value = ValueFunction::new(
            plant.obs_dim(),
            &value_arch(&config),
            &mut stream(config.seed, Stream::Init, 0),
        );
        value.adam_mut().set_lr(config.value_learning_rate);
        let slots = rollout::new_slots(
            plant.as_ref(),
            config.num_envs,
            &mut stream(config.seed, Stream::Rollout, u64::MAX),
        );
        Ok(Self::assemble(config, plant, policy, value, slots))
    }

    fn assemble(
        config: TrainConfig,
        plant: Box<dyn Plant>,
        policy: Policy,
        value: ValueFunction,
        slots: Vec<EnvSlot>,
    ) -> Self {
        let selection_starts = start_states(plant.as_ref(), config.seed, Stream::Selection, config.eval_episodes);
        Trainer {
            target_return: registry::target_return(plant.as_ref()),
            plant,
            encoding: encoding_of(&config),
            policy,
            value,
            slots,
            iteration: 0,
            timesteps: 0,
            wall_offset: 0.0,
            started: Instant::now(),
            samples: Vec::new(),
            best: None,
            averaged_entropy: 0.0,
            stopped_early: false,
            first_reach_target: None,
            selection_starts,
            cart: CartWorkspace::new(),
            times: PhaseTimes::default(),
            config,
        }
    }

    /// Continues a run from a checkpoint, refusing one whose parts do not fit its own config
    /// (a damaged file, or one written by a build with other network sizes): every size is
    /// checked here, so that nothing further down can panic on it or silently fall back.
    pub fn from_checkpoint(cp: Checkpoint) -> Result<Self, Error> {
        let plant = registry::make(&cp.config.env_id)?;
        Self::from_checkpoint_with_plant(cp, plant)
    }

    /// [`Trainer::from_checkpoint`] on the caller's own plant.
    pub fn from_checkpoint_with_plant(cp: Checkpoint, plant: Box<dyn Plant>) -> Result<Self, Error> {
        cp.config.validate()?;
        check_plant(&cp.config, plant.as_ref())?;
        let initial = initial_policy(&cp.config, plant.as_ref())?;
        let (obs_dim, kind) = (plant.obs_dim(), initial.tree().kind());
        let tree = cp
            .tree
            .to_tree(obs_dim, kind)
            .map_err(|e| Error::Checkpoint(format!("checkpoint tree: {e}")))?;
        cp.tree
            .check_samples()
            .map_err(|e| Error::Checkpoint(format!("checkpoint tree: {e}")))?;
        if let Some(best) = &cp.best {
            best.tree
                .to_tree(obs_dim, kind)
                .map_err(|e| Error::Checkpoint(format!("checkpoint best tree: {e}")))?;
            best.tree
                .check_samples()
                .map_err(|e| Error::Checkpoint(format!("checkpoint best tree: {e}")))?;
        }
        let sizes = value_arch(&cp.config).sizes(obs_dim);
        if cp.value_sizes != sizes {
            return Err(Error::Checkpoint(format!(
                "checkpoint value network: layer sizes {:?}, the config's network has {sizes:?}",
                cp.value_sizes
            )));
        }
        let n_params = Mlp::zeros(&sizes).num_params();
        if cp.value_params.len() != n_params {
            return Err(Error::Checkpoint(format!(
                "checkpoint value network: {} parameters, a {sizes:?} network has {n_params}",
                cp.value_params.len()
            )));
        }
        if !cp.value_adam.is_sized_for(n_params) {
            return Err(Error::Checkpoint(format!(
                "checkpoint value optimizer: moments sized for {} parameters, the network has {n_params}",
                cp.value_adam.num_params()
            )));
        }
        if cp.slots.len() != cp.config.num_envs {
            return Err(Error::Checkpoint(format!(
                "checkpoint rollout: {} environment slots, the config runs {} environments",
                cp.slots.len(),
                cp.config.num_envs
            )));
        }
        let mut scratch = plant.clone_box();
        for (e, slot) in cp.slots.iter().enumerate() {
            scratch.restore(&slot.state).map_err(|why| {
                Error::Checkpoint(format!(
                    "checkpoint rollout: environment slot {e} is not a {} state: {why}",
                    plant.id()
                ))
            })?;
        }
        let policy = initial.with_tree(tree);
        let net = Mlp::from_params(&cp.value_sizes, &cp.value_params);
        let value = ValueFunction::from_parts(net, cp.value_adam);
        let mut t = Self::assemble(cp.config, plant, policy, value, cp.slots);
        t.iteration = cp.iteration;
        t.timesteps = cp.timesteps;
        t.wall_offset = cp.wall_seconds;
        t.samples = cp.tree.samples;
        t.best = cp.best;
        t.averaged_entropy = cp.averaged_entropy;
        t.stopped_early = cp.stopped_early;
        t.first_reach_target = cp.first_reach_target;
        Ok(t)
    }

    /// The state after the iterations run so far.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            config: self.config.clone(),
            iteration: self.iteration,
            timesteps: self.timesteps,
            wall_seconds: self.wall_seconds(),
            tree: StoredTree::from_tree(self.policy.tree(), &self.samples),
            best: self.best.clone(),
            slots: self.slots.clone(),
            value_sizes: self.value.net().sizes().to_vec(),
            value_params: self.value.net().params().to_vec(),
            value_adam: self.value.adam().clone(),
            averaged_entropy: self.averaged_entropy,
            stopped_early: self.stopped_early,
            first_reach_target: self.first_reach_target,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Iterations completed.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// Environment steps so far.
    pub fn timesteps(&self) -> u64 {
        self.timesteps
    }

    /// Wall seconds, including those before a resume.
    pub fn wall_seconds(&self) -> f64 {
        self.wall_offset + self.started.elapsed().as_secs_f64()
    }

    /// The best tree so far.
    pub fn best(&self) -> Option<&BestTree> {
        self.best.as_ref()
    }

    /// When the evaluation first reached the plant's target return.
    pub fn first_reach_target(&self) -> Option<(u64, f64)> {
        self.first_reach_target
    }

    /// The return the first reach is measured at (see [`registry::target_return`]).
    pub fn target_return(&self) -> Option<f64> {
        self.target_return
    }

    /// The plant being trained on.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// True when all iterations ran or the early stop fired.
    pub fn finished(&self) -> bool {
        self.stopped_early || self.iteration >= self.config.max_iterations
    }

    /// The early stop fired.
    pub fn stopped_early(&self) -> bool {
        self.stopped_early
    }

    /// The current policy.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The observation encoding.
    pub fn encoding(&self) -> Option<FixedPoint> {
        self.encoding
    }

    /// The policy to deploy: the best tree found by evaluation (or the current one if none was
    /// evaluated yet) and its per-node sample counts.
    pub fn best_policy(&self) -> (Policy, Vec<u64>) {
        match &self.best {
            Some(b) => {
                // Valid by construction: stored from a fitted tree, or checked by `from_checkpoint`.
                let tree = b
                    .tree
                    .to_tree(self.plant.obs_dim(), self.policy.tree().kind())
                    .expect("the best tree was validated");
                (self.policy.with_tree(tree), b.tree.samples.clone())
            }
            None => (self.policy.clone(), self.samples.clone()),
        }
    }

    /// Per batch step: V(final observation) at each time-limit done (in the critic's reward
    /// units), 0 elsewhere.
    fn truncation_values(&self, batch: &rollout::Batch) -> Vec<f64> {
        let mut out = vec![0.0; batch.len()];
        if batch.truncations.is_empty() {
            return out;
        }
        let obs: Vec<f32> = batch.truncations.iter().flat_map(|(_, o)| o.iter().copied()).collect();
        let mut v = vec![0.0f32; batch.truncations.len()];
        self.value.predict(&obs, &mut v);
        for ((i, _), v) in batch.truncations.iter().zip(v) {
            out[*i] = f64::from(v);
        }
        out
    }

    /// Per environment: V(observation after its last step) when that step did not end the
    /// episode (the batch cut it), else 0 (the done already cuts the bootstrap). A plant whose
    /// batches always end on a done never calls the critic here.
    fn batch_end_values(&self, batch: &rollout::Batch, n_envs: usize) -> Vec<f64> {
        let mut out = vec![0.0; n_envs];
        if batch.unfinished.is_empty() {
            return out;
        }
        let obs: Vec<f32> = batch.unfinished.iter().flat_map(|(_, o)| o.iter().copied()).collect();
        let mut v = vec![0.0f32; batch.unfinished.len()];
        self.value.predict(&obs, &mut v);
        for ((e, _), v) in batch.unfinished.iter().zip(v) {
            out[*e] = f64::from(v);
        }
        out
    }

    /// Runs one iteration. Returns `None` when the run is finished (nothing was done).
    pub fn step(&mut self) -> Option<IterationMetrics> {
        if self.finished() {
            return None;
        }
        let cfg = self.config.clone();
        let t = self.iteration;
        let n_steps = cfg.simulation_steps / cfg.num_envs;

        // 1. Rollout.
        let clock = Instant::now();
        let mut rng = stream(cfg.seed, Stream::Rollout, t as u64);
        let batch = rollout::collect(
            self.plant.as_ref(),
            &mut self.slots,
            &self.policy,
            self.encoding,
            n_steps,
            &mut rng,
        );
        self.timesteps += batch.len() as u64;
        self.times.rollout += clock.elapsed().as_secs_f64();

        // 2–6. Values, GAE, returns, normalized advantages.
        let clock = Instant::now();
        let n = batch.len();
        let mut v_old = vec![0.0f32; n];
        self.value.predict(&batch.obs, &mut v_old);
        let v_old64: Vec<f64> = v_old.iter().map(|v| f64::from(*v)).collect();
        // The reference bootstraps the batch end with 0, right only when every batch ends on a
        // done (Pendulum's 10 000 steps are 50 whole episodes); the improved mode bootstraps an
        // episode the batch cut with V of its next observation, as it does at a time limit.
        let bootstrap = if cfg.bootstrap_truncation {
            self.batch_end_values(&batch, cfg.num_envs)
        } else {
            vec![0.0; cfg.num_envs]
        };
        let scaled: Vec<f64>;
        let rewards = if cfg.reward_scale == 1.0 {
            &batch.rewards
        } else {
            scaled = batch.rewards.iter().map(|r| r * cfg.reward_scale).collect();
            &scaled
        };
        let done_values = cfg.bootstrap_truncation.then(|| self.truncation_values(&batch));
        let raw_adv = gae::advantages_with_truncation(
            rewards,
            &v_old64,
            &batch.dones,
            &bootstrap,
            done_values.as_deref(),
            cfg.num_envs,
            cfg.gamma,
            cfg.gae_lambda,
        );
        let returns: Vec<f32> = raw_adv.iter().zip(&v_old64).map(|(a, v)| (a + v) as f32).collect();
        let mut adv = raw_adv;
        if cfg.normalize_advantage {
            gae::normalize(&mut adv);
        }

        // Old outputs of the current tree (needed for the entropy statistic before the value update).
        let k = self.policy.tree().kind().stride();
        let leaf_ids: Vec<usize> = (0..n)
            .map(|i| self.policy.tree().leaf_id(batch.obs_row(i)).unwrap_or(0))
            .collect();
        let z_old = outputs(self.policy.tree(), &leaf_ids);
        let mean_entropy = surrogate::mean_softmax_entropy(&z_old, k);

        // 7. Early stop (every 100 iterations, on the mean entropy of the last 100).
        let check_entropy = cfg.algo == Algo::Dtpo || !cfg.honour_early_stop_flag;
        let threshold = if cfg.honour_early_stop_flag {
            cfg.early_stop_entropy
        } else {
            0.01
        };
        if check_entropy && t.is_multiple_of(100) && t != 0 && self.averaged_entropy < threshold {
            self.stopped_early = true;
            return None;
        }

        // 8. Value update.
        let clip = cfg.value_clip.map(|c| c as f32);
        let value_loss = self.value.update_clipped(
            &batch.obs,
            &returns,
            &v_old,
            clip,
            cfg.value_epochs,
            cfg.value_minibatch,
            &mut stream(cfg.seed, Stream::Value, t as u64),
        );
        let ev = explained_variance(&v_old, &returns);
        self.times.value += clock.elapsed().as_secs_f64();

        // 9. Old log-probabilities / probabilities and the entropy average.
        if t.is_multiple_of(100) {
            self.averaged_entropy = 0.0;
        }
        self.averaged_entropy += 0.01 * mean_entropy;

        let mut metrics = IterationMetrics {
            iteration: t,
            value_loss: f64::from(value_loss),
            explained_variance: ev,
            train_return: (!batch.episode_returns.is_empty()).then(|| rollout::mean(&batch.episode_returns)),
            ..IterationMetrics::default()
        };

        // 10–12. Tree update.
        if t >= cfg.warmup_iterations {
            let clock = Instant::now();
            self.update_tree(&batch, &adv, &z_old, t, &mut metrics);
            self.times.tree += clock.elapsed().as_secs_f64();
        }
        metrics.sigma = leaf_sigma(self.policy.tree());
        metrics.leaves = self.policy.tree().n_leaves();

        // 13. Evaluation and best-tree selection.
        if t >= cfg.warmup_iterations && t.is_multiple_of(cfg.eval_interval) {
            let clock = Instant::now();
            let (eval, score) = self.evaluate_for_selection(t);
            let ret = eval.mean_return();
            metrics.eval_return = Some(ret);
            metrics.eval_discounted = Some(eval.mean_discounted());
            if self.best.as_ref().is_none_or(|b| score > b.score) {
                self.best = Some(BestTree {
                    tree: StoredTree::from_tree(self.policy.tree(), &self.samples),
                    score,
                    eval_return: ret,
                    iteration: t,
                    timesteps: self.timesteps,
                });
            }
            if self.target_return.is_some_and(|target| ret >= target) && self.first_reach_target.is_none() {
                self.first_reach_target = Some((self.timesteps, self.wall_seconds()));
            }
            self.times.eval += clock.elapsed().as_secs_f64();
        }
        metrics.best_score = self.best.as_ref().map(|b| b.score);
        self.iteration += 1;
        metrics.timesteps = self.timesteps;
        metrics.wall_seconds = self.wall_seconds();
        Some(metrics)
    }

    fn evaluate_for_selection(&self, t: usize) -> (Evaluation, f64) {
        let cfg = &self.config;
        match cfg.selection {
            Selection::Fresh => {
                let mut rng = stream(cfg.seed, Stream::Eval, t as u64);
                let mut scratch = self.plant.clone_box();
                let starts: Vec<PlantState> = (0..cfg.eval_episodes)
                    .map(|_| rollout::draw_start_state(scratch.as_mut(), &mut rng))
                    .collect();
                let e = rollout::evaluate(self.plant.as_ref(), &self.policy, self.encoding, &starts, cfg.gamma);
                let s = e.mean_discounted();
                (e, s)
            }
            Selection::Fixed => {
                let e = rollout::evaluate(
                    self.plant.as_ref(),
                    &self.policy,
                    self.encoding,
                    &self.selection_starts,
                    cfg.gamma,
                );
                let s = e.mean_return();
                (e, s)
            }
        }
    }

    fn update_tree(&mut self, batch: &rollout::Batch, adv: &[f64], z_old: &[f64], t: usize, m: &mut IterationMetrics) {
        let cfg = self.config.clone();
        let kind = self.policy.tree().kind();
        let k = kind.stride();
        let n = batch.len();
        let obs_dim = batch.obs_dim;
        let discrete = cfg.algo == Algo::Dtpo;
        // Per-dimension action bounds of DTPO-c (the leaf means and the μ targets are clipped to them).
        let (low, high): (Vec<f32>, Vec<f32>) = match &self.policy {
            Policy::Continuous { low, high, .. } => (low.clone(), high.clone()),
            Policy::Discrete { .. } => (Vec::new(), Vec::new()),
        };
        let (low64, high64): (Vec<f64>, Vec<f64>) = (
            low.iter().map(|v| f64::from(*v)).collect(),
            high.iter().map(|v| f64::from(*v)).collect(),
        );
        let dim = low.len();
        // Old-policy quantities, fixed for all candidates of this iteration.
        let prev_logp: Vec<f64> = if discrete {
            Vec::new()
        } else {
            (0..n)
                .map(|i| surrogate::diag_gaussian_logp(batch.action_row(i), &z_old[k * i..k * (i + 1)]))
                .collect()
        };
        let prev_proba: Vec<f64> = if discrete {
            let mut p = vec![0.0; z_old.len()];
            let mut memo = surrogate::SoftmaxMemo::default();
            for (o, z) in p.chunks_exact_mut(k).zip(z_old.chunks_exact(k)) {
                o.copy_from_slice(memo.get(z));
            }
            p
        } else {
            Vec::new()
        };
        let loss = |z: &[f64], grad: Option<&mut [f64]>| {
            if discrete {
                surrogate::discrete_surrogate(z, k, &batch.actions, &prev_proba, adv, cfg.ppo_epsilon, grad)
            } else {
                surrogate::continuous_surrogate(z, &batch.actions, &prev_logp, adv, cfg.ppo_epsilon, grad)
            }
        };
        let loss_before = loss(z_old, None);
        let random_state = (stream(cfg.seed, Stream::Cart, t as u64).next_u64() % 100_000) as u32;
        let eta = if cfg.anneal_lr {
            cfg.learning_rate * (1.0 - t as f64 / cfg.max_iterations as f64)
        } else {
            cfg.learning_rate
        };
        let sigma = sigma_schedule_from(t, cfg.max_iterations, cfg.sigma_decay_start) as f32;
        let params = CartParams {
            max_leaf_nodes: Some(cfg.max_leaf_nodes),
            max_depth: cfg.max_depth,
            min_samples_split: 2,
            min_samples_leaf: 1,
            random_state,
        };

        let encoding = self.encoding;
        let sigma_mode = cfg.sigma;
        let leaf = |v: &[f64]| -> Vec<f32> {
            if discrete {
                return surrogate::discrete_leaf(v);
            }
            let mut out = Vec::with_capacity(2 * dim);
            for j in 0..dim {
                let mut mean = (v[j] as f32).clamp(low[j], high[j]);
                if let Some(fp) = encoding {
                    mean = fp.dequantize(fp.quantize(mean)).clamp(low[j], high[j]);
                }
                out.push(mean);
            }
            for j in 0..dim {
                out.push(match sigma_mode {
                    SigmaMode::Schedule => sigma,
                    SigmaMode::Learned { min_std } => {
                        let ls = v[dim + j].clamp(min_std.ln(), 2.0);
                        (ls.exp() as f32).max(f32::MIN_POSITIVE)
                    }
                });
            }
            out
        };
        let mut z = z_old.to_vec();
        let mut grad = vec![0.0; z.len()];
        let mut best: Option<(f64, OwnedTree, Vec<u64>)> = None;
        for pass in 0..cfg.max_policy_updates {
            loss(&z, Some(&mut grad));
            m.grad_norm = match cfg.grad_clip_norm {
                Some(c) if !discrete => surrogate::clip_global_norm(&mut grad, c),
                _ => grad.iter().map(|g| g * g).sum::<f64>().sqrt(),
            };
            let targets = if discrete {
                surrogate::discrete_targets(&z, &grad, eta, k)
            } else {
                surrogate::continuous_targets(&z, &grad, eta, &low64, &high64)
            };
            if pass == 0 && cfg.refine {
                // Keep the structure, move the leaves: each leaf's value is the mean target of
                // the samples it holds (a leaf with none keeps its old value).
                if let Some(refined) = refit_leaves(self.policy.tree(), batch, &targets, k, &leaf) {
                    let ids: Vec<usize> = (0..n).map(|i| refined.leaf_id(batch.obs_row(i)).unwrap_or(0)).collect();
                    let after = loss(&outputs(&refined, &ids), None);
                    if best.as_ref().is_none_or(|(l, _, _)| after > *l) {
                        best = Some((after, refined, self.samples.clone()));
                    }
                }
            }
            let Ok(reg) = self.cart.fit(&batch.obs, obs_dim, &targets, k, &params) else {
                break;
            };
            let Ok((candidate, samples)) = to_tree(&reg, obs_dim, kind, leaf) else {
                break;
            };
            let ids: Vec<usize> = (0..n)
                .map(|i| candidate.leaf_id(batch.obs_row(i)).unwrap_or(0))
                .collect();
            z = outputs(&candidate, &ids);
            let after = loss(&z, None);
            if best.as_ref().is_none_or(|(l, _, _)| after > *l) {
                best = Some((after, candidate, samples));
            }
        }
        m.surrogate_before = loss_before;
        match best {
            Some((after, tree, samples)) if after >= loss_before => {
                self.policy = self.policy.with_tree(tree);
                self.samples = samples;
                m.accepted = true;
                m.surrogate = after;
            }
            _ => m.surrogate = loss_before,
        }
    }

    /// The final evaluation of the best tree on `episodes` start states of the final stream.
    pub fn final_evaluation(&self, episodes: usize) -> Evaluation {
        let (policy, _) = self.best_policy();
        rollout::evaluate(
            self.plant.as_ref(),
            &policy,
            self.encoding,
            &final_start_states(self.plant.as_ref(), self.config.seed, episodes),
            self.config.gamma,
        )
    }
}

/// The current structure with every leaf re-estimated as the mean target of its samples.
fn refit_leaves(
    tree: &OwnedTree,
    batch: &rollout::Batch,
    targets: &[f64],
    k: usize,
    leaf: &dyn Fn(&[f64]) -> Vec<f32>,
) -> Option<OwnedTree> {
    let n_leaves = tree.n_leaves();
    let mut sums = vec![0.0f64; n_leaves * k];
    let mut counts = vec![0usize; n_leaves];
    for i in 0..batch.len() {
        let id = tree.leaf_id(batch.obs_row(i)).ok()?;
        counts[id] += 1;
        for j in 0..k {
            sums[id * k + j] += targets[i * k + j];
        }
    }
    let stride = tree.kind().stride();
    let mut params = Vec::with_capacity(n_leaves * stride);
    for id in 0..n_leaves {
        if counts[id] == 0 {
            params.extend_from_slice(&tree.params()[id * stride..(id + 1) * stride]);
        } else {
            let mean: Vec<f64> = sums[id * k..(id + 1) * k]
                .iter()
                .map(|s| s / counts[id] as f64)
                .collect();
            params.extend(leaf(&mean));
        }
    }
    OwnedTree::new(tree.obs_dim(), tree.kind(), tree.nodes().to_vec(), params).ok()
}

/// Per-sample outputs `Z` of a tree: DTPO-c `[μ, ln σ]`, DTPO logits `ln p`.
fn outputs(tree: &OwnedTree, leaf_ids: &[usize]) -> Vec<f64> {
    let stride = tree.kind().stride();
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(tree.n_leaves());
    for id in 0..tree.n_leaves() {
        rows.push(match tree.leaf_by_id(id) {
            Some(Leaf::Continuous { mean, std }) => mean
                .iter()
                .map(|m| f64::from(*m))
                .chain(std.iter().map(|s| f64::from(*s).ln()))
                .collect(),
            Some(Leaf::Discrete { probs, .. }) => probs.iter().map(|p| f64::from(*p).ln()).collect(),
            None => vec![0.0; stride],
        });
    }
    let mut z = Vec::with_capacity(leaf_ids.len() * stride);
    for id in leaf_ids {
        z.extend_from_slice(&rows[*id]);
    }
    z
}

fn leaf_sigma(tree: &OwnedTree) -> Option<f64> {
    match tree.leaf_by_id(0) {
        Some(Leaf::Continuous { std, .. }) => Some(f64::from(std[0])),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Preset;

    /// A budget small enough for the default test run.
    pub(crate) fn tiny(algo: Algo) -> TrainConfig {
        let mut c = TrainConfig::preset(Preset::Default, algo);
        c.simulation_steps = 1000;
        c.max_iterations = 12;
        c.max_leaf_nodes = 8;
        c.eval_interval = 3;
        c.eval_episodes = 3;
        c.evaluation_rollouts = 5;
        c.num_discrete_actions = 3;
        c
    }

    fn run_all(mut t: Trainer) -> (Trainer, Vec<IterationMetrics>) {
        let mut rows = Vec::new();
        while let Some(m) = t.step() {
            rows.push(m);
        }
        (t, rows)
    }

    fn without_wall(mut rows: Vec<IterationMetrics>) -> Vec<IterationMetrics> {
        for r in &mut rows {
            r.wall_seconds = 0.0;
        }
        rows
    }

    #[test]
    fn same_seed_same_tree_bit_for_bit() {
        for algo in [Algo::DtpoC, Algo::Dtpo] {
            let (a, ra) = run_all(Trainer::new(tiny(algo)).unwrap());
            let (b, rb) = run_all(Trainer::new(tiny(algo)).unwrap());
            let bits = |t: &Trainer| {
                postcard::to_stdvec(&{
                    let mut cp = t.checkpoint();
                    cp.wall_seconds = 0.0;
                    cp.first_reach_target = None;
                    cp
                })
                .unwrap()
            };
            assert_eq!(bits(&a), bits(&b), "{algo:?}");
            assert_eq!(without_wall(ra), without_wall(rb));
            let mut other = tiny(algo);
            other.seed = 2;
            let (c, _) = run_all(Trainer::new(other).unwrap());
            assert_ne!(c.checkpoint().tree, a.checkpoint().tree);
        }
    }

    #[test]
    fn resumed_run_ends_with_the_same_tree() {
        let (whole, rows_whole) = run_all(Trainer::new(tiny(Algo::DtpoC)).unwrap());
        let mut first = Trainer::new(tiny(Algo::DtpoC)).unwrap();
        let mut rows = Vec::new();
        for _ in 0..5 {
            rows.push(first.step().unwrap());
        }
        let bytes = postcard::to_stdvec(&first.checkpoint()).unwrap();
        drop(first);
        let cp: Checkpoint = postcard::from_bytes(&bytes).unwrap();
        let (resumed, rest) = run_all(Trainer::from_checkpoint(cp).unwrap());
        rows.extend(rest);
        assert_eq!(resumed.checkpoint().tree, whole.checkpoint().tree);
        assert_eq!(resumed.best(), whole.best());
        assert_eq!(resumed.value.net().params(), whole.value.net().params());
        assert_eq!(without_wall(rows), without_wall(rows_whole));
    }

    #[test]
    fn a_checkpoint_asking_for_endless_selection_episodes_is_refused_not_allocated() {
        // Found by dtpo-fuzz: the selection start states are drawn on resume, so a checkpoint
        // with a huge eval_episodes aborted the trainer (memory allocation failed).
        let mut cp = Trainer::new(tiny(Algo::DtpoC)).unwrap().checkpoint();
        cp.config.eval_episodes = 1 << 40;
        let err = Trainer::from_checkpoint(cp).err().unwrap().to_string();
        assert!(err.contains("eval_episodes must be at most 100000"), "{err}");
    }

    #[test]
    fn rejected_candidates_leave_the_tree_and_its_sigma_alone() {
        let mut cfg = tiny(Algo::DtpoC);
        cfg.max_iterations = 20; // σ decays over the last 5 iterations, where rejections show up
        let mut t = Trainer::new(cfg).unwrap();
        let mut saw_accept = false;
        while !t.finished() {
            let before = t.checkpoint().tree;
            let m = t.step().unwrap();
            assert_eq!(m.accepted, m.surrogate >= m.surrogate_before && m.accepted);
            let after = t.checkpoint().tree;
            if m.accepted {
                saw_accept = true;
                assert!(m.surrogate >= m.surrogate_before);
                let sigma = surrogate::sigma_schedule(m.iteration, 20) as f32;
                assert!(after.params.chunks(2).all(|p| p[1] == sigma));
            } else {
                assert_eq!(
                    before, after,
                    "a rejected update changed the tree at iteration {}",
                    m.iteration
                );
            }
        }
        assert!(saw_accept);
    }

    #[test]
    fn fixed_point_runs_keep_leaf_means_on_the_grid() {
        let mut cfg = tiny(Algo::DtpoC);
        cfg.obs_encoding = ObsEncodingConfig::Fixed(8);
        let (t, _) = run_all(Trainer::new(cfg).unwrap());
        let fp = FixedPoint::new(8).unwrap();
        let (policy, _) = t.best_policy();
        for (i, v) in policy.tree().params().iter().enumerate() {
            if i % 2 == 0 {
                assert!(fp.is_on_grid(*v), "mean {v} off the grid");
            }
        }
    }

    #[test]
    fn discrete_leaves_are_distributions() {
        let (t, _) = run_all(Trainer::new(tiny(Algo::Dtpo)).unwrap());
        let tree = t.policy().tree();
        for row in tree.params().chunks(3) {
            let s: f32 = row.iter().sum();
            assert!((s - 1.0).abs() < 1e-4, "{row:?}");
        }
    }
}
