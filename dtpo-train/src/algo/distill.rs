//! Distillation of a teacher policy into a small tree: DAgger (Ross et al. 2011) with VIPER's
//! resampling (Bastani et al. 2018).
//!
//! Iteration `i` rolls out a driver for `steps_per_iteration` steps from fresh start states (the
//! `Rollout` stream of the seed at `i`): the teacher at iteration 0, the tree fitted at `i − 1`
//! after it. Every state visited is labelled with the teacher's deterministic action and
//! weighted (VIPER: how much a wrong action there costs; plain DAgger: 1), added to the
//! aggregated data set, and a CART tree with `max_leaf_nodes` leaves is fitted to the whole set
//! (VIPER: to `max_samples` rows drawn from it with probability ∝ weight, from the `Cart`
//! stream at `i`). A discrete plant's tree is fitted to one-hot labels (squared error on one-hot
//! targets is the Gini criterion), so its leaves hold the class frequencies and act by argmax; a
//! box plant's to the action vector, its leaves the mean action. Each fitted tree is scored on
//! the fixed selection start states (the `Selection` stream), never on the final evaluation's,
//! and the best is kept (ties keep the earlier).
//!
//! VIPER's weight for the project's neural teachers ([`BaselineTeacher`]): on a discrete plant
//! the gap between the largest and the smallest logit of PPO's categorical head. For an
//! entropy-regularized policy `log π(a|s) = (Q(s,a) − V(s))/α`, so the logit gap is the Q-gap
//! `max_a Q − min_a Q` up to the constant `α`: the advantage-based proxy of VIPER's Q-gap, with
//! no plant step. On a box plant there is no finite action set to take a gap over, and the
//! weight is 1 (plain DAgger).
//!
//! A step is a pure function of the checkpoint (data set, current and best trees, iteration)
//! and the seed, single-threaded, so a resumed run is bit-identical to an uninterrupted one.

use crate::algo::baselines::{BaselineTrainer, PolicyScratch};
use crate::algo::dtpo::StoredTree;
use crate::error::Error;
use crate::learn::cart::{CartParams, CartWorkspace};
use crate::learn::convert::to_tree;
use crate::rng::{Stream, stream};
use crate::sim::plant::{Plant, PlantState};
use crate::sim::policy::Policy;
use crate::sim::rollout::{evaluate, start_states};
use dtpo_core::env::ActionSpace;
use dtpo_core::tree::OwnedTree;
use rand_core::Rng;
use serde::{Deserialize, Serialize};

/// A policy to imitate.
pub trait Teacher {
    /// The teacher's deterministic action for the raw observation `obs`, into `action` (the
    /// plant's action width; a discrete plant's action index as `f32`).
    fn action(&mut self, obs: &[f32], action: &mut [f32]);

    /// VIPER's weight of the state: how much a wrong action costs there (non-negative). Plain
    /// DAgger: 1 everywhere.
    fn weight(&mut self, _obs: &[f32]) -> f64 {
        1.0
    }

    /// The label (into `action`) and the weight of the state `plant` is in, whose observation
    /// is `obs`. A teacher that looks ahead from the state itself ([`rollout::RolloutTeacher`])
    /// overrides this; the others label from the observation alone.
    fn label(&mut self, _plant: &dyn Plant, obs: &[f32], action: &mut [f32]) -> f64 {
        self.action(obs, action);
        self.weight(obs)
    }
}

/// Any closure writing the action is a teacher with unit weights.
impl<F: FnMut(&[f32], &mut [f32])> Teacher for F {
    fn action(&mut self, obs: &[f32], action: &mut [f32]) {
        self(obs, action)
    }
}

/// A trained RPO/PPO baseline as a teacher: its deterministic policy, and on a discrete plant
/// the logit gap as VIPER's weight (see the module documentation).
#[derive(Debug)]
pub struct BaselineTeacher<'a> {
    trainer: &'a BaselineTrainer,
    scratch: PolicyScratch,
}

impl<'a> BaselineTeacher<'a> {
    /// The teacher of `trainer`'s current networks.
    pub fn new(trainer: &'a BaselineTrainer) -> Self {
        BaselineTeacher {
            trainer,
            scratch: PolicyScratch::default(),
        }
    }
}

impl Teacher for BaselineTeacher<'_> {
    fn action(&mut self, obs: &[f32], action: &mut [f32]) {
        self.trainer.deterministic_action(obs, action, &mut self.scratch);
    }

    fn weight(&mut self, obs: &[f32]) -> f64 {
        if !matches!(self.trainer.plant().action_space(), ActionSpace::Discrete(_)) {
            return 1.0;
        }
        // The logits of what the networks see: the observation normalized as the run does
        // (the zoo's Acrobot teacher normalizes; the raw observation gave another state's gap).
        let logits = self.trainer.actor_outputs(obs, &mut self.scratch);
        let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let min = logits.iter().copied().fold(f32::INFINITY, f32::min);
        let gap = f64::from(max) - f64::from(min);
        if gap.is_finite() { gap.max(0.0) } else { 0.0 }
    }
}

/// How visited states are weighted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Weighting {
    /// VIPER: fit to rows resampled with probability ∝ the teacher's weight.
    Viper,
    /// DAgger: fit to every row.
    Dagger,
}

/// The settings of a distillation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistillConfig {
    /// The plant (as `--env` names it).
    pub env_id: String,
    /// Seed of every stream.
    pub seed: u64,
    /// DAgger iterations (iteration 0 rolls out the teacher).
    pub iterations: usize,
    /// Environment steps rolled out per iteration.
    pub steps_per_iteration: usize,
    /// Leaf budget of the tree (at least 2).
    pub max_leaf_nodes: usize,
    /// VIPER: rows drawn from the aggregated set for each fit.
    pub max_samples: usize,
    /// VIPER or plain DAgger.
    pub weighting: Weighting,
    /// Selection episodes scoring every iterate.
    pub eval_episodes: usize,
    /// Episodes of the final evaluation.
    pub evaluation_rollouts: usize,
    /// After the last iteration, refine the selected tree ([`crate::algo::refine`]) with at
    /// most this many candidate evaluations on the same selection episodes (0 = off).
    pub refine_budget: usize,
    /// The algorithm of a teacher trained in the same command.
    pub teacher_algo: crate::algo::baselines::Variant,
    /// Environment steps of a teacher trained in the same command (`None`: its script's, but
    /// 1 M for RPO, whose script's 8 M take minutes).
    pub teacher_timesteps: Option<u64>,
}

impl DistillConfig {
    /// The defaults for `env_id`: VIPER, 15 iterations of 10 000 steps, 16 leaves, a PPO
    /// teacher (see [`DistillConfig::for_actions`] for the teacher by action space).
    pub fn new(env_id: &str) -> Self {
        DistillConfig {
            env_id: env_id.to_owned(),
            seed: 1,
            iterations: 15,
            steps_per_iteration: 10_000,
            max_leaf_nodes: 16,
            max_samples: 50_000,
            weighting: Weighting::Viper,
            eval_episodes: 20,
            evaluation_rollouts: 1000,
            refine_budget: 0,
            teacher_algo: crate::algo::baselines::Variant::Ppo,
            teacher_timesteps: None,
        }
    }

    /// [`DistillConfig::new`] with the teacher that learns the plant best: PPO (`ppo.py`) on
    /// discrete actions; on a box RPO (`ppo_continuous_action.py` reaches −984 on Pendulum-v1 in
    /// 1 M steps where RPO reaches −152; docs/paper.md), unless the plant's PPO has a tuned
    /// preset ([`crate::algo::baselines::plant_tune`]: the zoo's PPO on
    /// gym:LunarLanderContinuous-v3, median 259.4 against RPO's 207.4, whose 32-leaf students
    /// score 192.7 against 170.9; docs/results.md, "Zoo teachers on the continuous lander").
    pub fn for_actions(env_id: &str, actions: &ActionSpace<Vec<f32>>) -> Self {
        use crate::algo::baselines::{Variant, plant_tune};
        let mut c = Self::new(env_id);
        if matches!(actions, ActionSpace::Box { .. }) && plant_tune(env_id, Variant::Ppo).is_none() {
            c.teacher_algo = Variant::Rpo;
        }
        c
    }

    /// Every field usable.
    pub fn validate(&self) -> Result<(), Error> {
        let at_least = |field: &'static str, v: usize, min: usize| {
            if v < min {
                Err(Error::config(field, format!("must be at least {min}")))
            } else {
                Ok(())
            }
        };
        at_least("iterations", self.iterations, 1)?;
        at_least("steps_per_iteration", self.steps_per_iteration, 1)?;
        at_least("max_leaf_nodes", self.max_leaf_nodes, 2)?;
        at_least("max_samples", self.max_samples, 1)?;
        at_least("eval_episodes", self.eval_episodes, 1)?;
        at_least("evaluation_rollouts", self.evaluation_rollouts, 1)
    }
}

/// The resumable state of a distillation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistillCheckpoint {
    /// The settings.
    pub config: DistillConfig,
    /// Iterations completed.
    pub iteration: usize,
    /// Aggregated raw observations, `n × obs_dim`.
    pub obs: Vec<f32>,
    /// The teacher's actions, `n × action width`.
    pub labels: Vec<f32>,
    /// Their weights.
    pub weights: Vec<f64>,
    /// The tree fitted last (the next iteration's driver).
    pub current: Option<StoredTree>,
    /// The best tree so far, its selection return and iteration.
    pub best: Option<(StoredTree, f64, usize)>,
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq)]
pub struct DistillMetrics {
    /// The iteration just completed (0-based).
    pub iteration: usize,
    /// Rows in the aggregated set.
    pub samples: usize,
    /// The new tree's mean return on the selection episodes.
    pub selection_return: f64,
    /// Share of this iteration's visited states where the new tree does what the teacher does
    /// (a box plant: within 1 % of the box width in every dimension).
    pub agreement: f64,
    /// Mean return of the episodes the driver finished in this iteration.
    pub driver_return: Option<f64>,
}

/// A distillation in progress on one plant.
#[derive(Debug)]
pub struct Distiller {
    plant: Box<dyn Plant>,
    template: Policy,
    selection: Vec<PlantState>,
    state: DistillCheckpoint,
    cart: CartWorkspace,
}

/// σ written into a distilled continuous leaf (unused by the deterministic tree).
const LEAF_STD: f32 = 0.1;

impl Distiller {
    /// A new distillation of `config` on `plant` (whose id must be `config.env_id`).
    pub fn new(config: DistillConfig, plant: Box<dyn Plant>) -> Result<Self, Error> {
        Self::from_checkpoint(
            DistillCheckpoint {
                config,
                iteration: 0,
                obs: Vec::new(),
                labels: Vec::new(),
                weights: Vec::new(),
                current: None,
                best: None,
            },
            plant,
        )
    }

    /// Continues from a checkpoint; every size is checked against the plant.
    pub fn from_checkpoint(cp: DistillCheckpoint, plant: Box<dyn Plant>) -> Result<Self, Error> {
        cp.config.validate()?;
        if cp.config.env_id != plant.id() {
            return Err(Error::Plant(format!(
                "the distillation is for {}, the plant is {}",
                cp.config.env_id,
                plant.id()
            )));
        }
        let obs_dim = plant.obs_dim();
        let template = match plant.action_space() {
            ActionSpace::Box { low, high } => Policy::initial_continuous(obs_dim, low, high),
            ActionSpace::Discrete(n) => Policy::initial_discrete(obs_dim, (0..n).map(|i| vec![i as f32]).collect()),
        };
        let width = plant.action_space().dim();
        let n = cp.weights.len();
        let bad = |what: &str| Err(Error::Checkpoint(format!("distillation checkpoint: {what}")));
        if cp.obs.len() != n * obs_dim || cp.labels.len() != n * width {
            return bad("the data set's sizes do not match the plant");
        }
        if cp.iteration > cp.config.iterations {
            return bad("more iterations than the configuration runs");
        }
        let kind = template.tree().kind();
        for t in cp.current.iter().chain(cp.best.as_ref().map(|b| &b.0)) {
            OwnedTree::new(obs_dim, kind, t.nodes.clone(), t.params.clone())
                .map_err(|e| Error::Checkpoint(format!("distillation checkpoint: a tree: {e}")))?;
        }
        let selection = start_states(
            plant.as_ref(),
            cp.config.seed,
            Stream::Selection,
            cp.config.eval_episodes,
        );
        Ok(Distiller {
            plant,
            template,
            selection,
            state: cp,
            cart: CartWorkspace::new(),
        })
    }

    /// The state after the iterations so far.
    pub fn checkpoint(&self) -> &DistillCheckpoint {
        &self.state
    }

    /// The settings.
    pub fn config(&self) -> &DistillConfig {
        &self.state.config
    }

    /// The plant.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// Iterations completed.
    pub fn iteration(&self) -> usize {
        self.state.iteration
    }

    /// True when every iteration ran.
    pub fn finished(&self) -> bool {
        self.state.iteration >= self.state.config.iterations
    }

    /// The selection start states.
    pub fn selection(&self) -> &[PlantState] {
        &self.selection
    }

    fn policy_of(&self, t: &StoredTree) -> Policy {
        let tree = self.template.tree();
        let tree = OwnedTree::new(tree.obs_dim(), tree.kind(), t.nodes.clone(), t.params.clone())
            .expect("trees are checked when loaded or fitted");
        self.template.with_tree(tree)
    }

    /// The best tree so far, its samples per node, selection return and iteration.
    pub fn best(&self) -> Option<(Policy, Vec<u64>, f64, usize)> {
        let (t, score, it) = self.state.best.as_ref()?;
        Some((self.policy_of(t), t.samples.clone(), *score, *it))
    }

    /// Runs one DAgger iteration; `None` when finished (nothing done).
    pub fn step(&mut self, teacher: &mut dyn Teacher) -> Option<DistillMetrics> {
        if self.finished() {
            return None;
        }
        let cfg = self.state.config.clone();
        let i = self.state.iteration;
        let obs_dim = self.plant.obs_dim();
        let width = self.plant.action_space().dim();
        let driver = self.state.current.as_ref().map(|t| self.policy_of(t));
        // Roll out the driver, labelling every visited state.
        let mut rng = stream(cfg.seed, Stream::Rollout, i as u64);
        let mut env = self.plant.clone_box();
        let (mut obs, mut next) = (vec![0.0f32; obs_dim], vec![0.0f32; obs_dim]);
        let (mut label, mut action) = (vec![0.0f32; width], vec![0.0f32; width]);
        let first = self.state.weights.len();
        let (mut returns, mut ret) = (Vec::new(), 0.0);
        env.reset(&mut rng, &mut obs);
        for _ in 0..cfg.steps_per_iteration {
            let w = teacher.label(env.as_ref(), &obs, &mut label);
            self.state.obs.extend_from_slice(&obs);
            self.state.labels.extend_from_slice(&label);
            self.state.weights.push(if w.is_finite() { w.max(0.0) } else { 0.0 });
            match &driver {
                Some(p) => p.deterministic_action(&obs, &mut action),
                None => action.copy_from_slice(&label),
            }
            let step = env.step(&action, &mut next);
            ret += step.reward;
            if step.done() {
                returns.push(ret);
                ret = 0.0;
                env.reset(&mut rng, &mut next);
            }
            std::mem::swap(&mut obs, &mut next);
        }
        let tree = self.fit(i);
        let policy = self.template.with_tree(
            OwnedTree::new(
                obs_dim,
                self.template.tree().kind(),
                tree.nodes.clone(),
                tree.params.clone(),
            )
            .expect("a converted CART tree is valid"),
        );
        let selection_return = evaluate(self.plant.as_ref(), &policy, None, &self.selection, 0.99).mean_return();
        let agreement = self.agreement(&policy, first);
        if self.state.best.as_ref().is_none_or(|(_, s, _)| selection_return > *s) {
            self.state.best = Some((tree.clone(), selection_return, i));
        }
        self.state.current = Some(tree);
        self.state.iteration += 1;
        Some(DistillMetrics {
            iteration: i,
            samples: self.state.weights.len(),
            selection_return,
            agreement,
            driver_return: (!returns.is_empty()).then(|| returns.iter().sum::<f64>() / returns.len() as f64),
        })
    }

    /// Share of the rows from `first` on where `policy` acts as labelled.
    fn agreement(&self, policy: &Policy, first: usize) -> f64 {
        let (obs_dim, width) = (self.plant.obs_dim(), self.plant.action_space().dim());
        let n = self.state.weights.len() - first;
        if n == 0 {
            return 1.0;
        }
        let tol: Vec<f32> = match self.plant.action_space() {
            ActionSpace::Box { low, high } => low.iter().zip(&high).map(|(l, h)| 0.01 * (h - l)).collect(),
            ActionSpace::Discrete(_) => vec![0.0; width],
        };
        let mut a = vec![0.0f32; width];
        let same = (first..first + n)
            .filter(|&r| {
                policy.deterministic_action(&self.state.obs[r * obs_dim..(r + 1) * obs_dim], &mut a);
                let l = &self.state.labels[r * width..(r + 1) * width];
                a.iter().zip(l).zip(&tol).all(|((x, y), t)| (x - y).abs() <= *t)
            })
            .count();
        same as f64 / n as f64
    }

    /// The rows the fit of iteration `i` uses: all of them (DAgger, or weights all zero), or
    /// `max_samples` drawn with probability ∝ weight (VIPER).
    fn training_rows(&self, i: usize) -> Vec<usize> {
        let w = &self.state.weights;
        let total: f64 = w.iter().sum();
        if self.state.config.weighting == Weighting::Dagger || total <= 0.0 || !total.is_finite() {
            return (0..w.len()).collect();
        }
        let mut cum = Vec::with_capacity(w.len());
        let mut acc = 0.0;
        for v in w {
            acc += v;
            cum.push(acc);
        }
        let mut rng = stream(self.state.config.seed, Stream::Cart, (i as u64) | (1 << 40));
        let mut rows: Vec<usize> = (0..self.state.config.max_samples)
            .map(|_| {
                let u = ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) * acc;
                cum.partition_point(|c| *c <= u).min(w.len() - 1)
            })
            .collect();
        rows.sort_unstable();
        rows
    }

    fn fit(&mut self, i: usize) -> StoredTree {
        let cfg = &self.state.config;
        let (obs_dim, width) = (self.plant.obs_dim(), self.plant.action_space().dim());
        let rows = self.training_rows(i);
        let actions = self.plant.action_space();
        let outputs = match actions {
            ActionSpace::Discrete(n) => n as usize,
            ActionSpace::Box { .. } => width,
        };
        let mut x = Vec::with_capacity(rows.len() * obs_dim);
        let mut y = Vec::with_capacity(rows.len() * outputs);
        for &r in &rows {
            x.extend_from_slice(&self.state.obs[r * obs_dim..(r + 1) * obs_dim]);
            let l = &self.state.labels[r * width..(r + 1) * width];
            match actions {
                ActionSpace::Discrete(n) => {
                    let a = (l[0].max(0.0) as usize).min(n as usize - 1);
                    y.extend((0..n as usize).map(|k| if k == a { 1.0 } else { 0.0 }));
                }
                ActionSpace::Box { .. } => y.extend(l.iter().map(|v| f64::from(*v))),
            }
        }
        let random_state = (stream(cfg.seed, Stream::Cart, i as u64).next_u64() % 100_000) as u32;
        let params = CartParams {
            max_leaf_nodes: Some(cfg.max_leaf_nodes),
            random_state,
            ..CartParams::default()
        };
        let kind = self.template.tree().kind();
        let leaf = |v: &[f64]| -> Vec<f32> {
            match &self.template {
                Policy::Discrete { .. } => v.iter().map(|p| *p as f32).collect(),
                Policy::Continuous { low, high, .. } => {
                    let mut out: Vec<f32> = v
                        .iter()
                        .zip(low.iter().zip(high))
                        .map(|(m, (l, h))| (*m as f32).clamp(*l, *h))
                        .collect();
                    out.extend(std::iter::repeat_n(LEAF_STD, v.len()));
                    out
                }
            }
        };
        let fitted = self
            .cart
            .fit(&x, obs_dim, &y, outputs, &params)
            .ok()
            .and_then(|reg| to_tree(&reg, obs_dim, kind, leaf).ok());
        match fitted {
            Some((tree, samples)) => StoredTree {
                nodes: tree.nodes().to_vec(),
                params: tree.params().to_vec(),
                samples,
            },
            // No rows to fit (cannot happen with at least one step per iteration): one leaf.
            None => StoredTree {
                nodes: self.template.tree().nodes().to_vec(),
                params: self.template.tree().params().to_vec(),
                samples: Vec::new(),
            },
        }
    }
}

pub mod rollout;

#[cfg(test)]
mod tests;
