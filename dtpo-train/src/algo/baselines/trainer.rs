//! The CleanRL training loop, one `num_envs · num_steps` iteration at a time, with checkpoints.
//!
//! Iteration `k` (1-based, as CleanRL counts): set the annealed learning rate → roll out
//! `num_steps` steps in each environment with `a ~ N(μ(s), σ)` (no noise) or
//! `a ~ Categorical(logits(s))`, storing the unclipped `a` (or the index), `logp(a)` and `V(s)`
//! → bootstrap with `V(next_obs)` per environment → GAE → `R = A + V` → `update_epochs` epochs
//! of shuffled minibatches (RPO noise on every forward) with a joint gradient-norm clip and one
//! Adam step each → optional `target_kl` break after an epoch.
//!
//! Randomness comes from `rng::stream(seed, …, k)`: `Rollout` (action noise and resets),
//! `PolicyShuffle` and `RpoNoise`; the initial reset uses `Rollout` at `u64::MAX` and the
//! initial parameters `Init`. So a checkpoint needs no generator state, only the parameters,
//! Adam, the wrapper statistics and the environments.

use std::time::Instant;

use crate::error::Error;
use crate::learn::gae;
use crate::learn::mlp::init::shuffle;
use crate::learn::mlp::{MlpScratch, explained_variance};
use crate::rng::{Stream, stream};
use crate::sim::plant::{Plant, PlantState};
use crate::sim::registry;
use crate::sim::rollout::Evaluation;
use dtpo_core::env::ActionSpace;
use dtpo_core::gaussian::standard_normal;
use serde::{Deserialize, Serialize};

use super::agent::{Agent, AgentOptimizer, Head};
use super::categorical;
use super::config::{BaselineConfig, Normalize};
use super::loss::{LossCoefs, LossScratch, Minibatch, MinibatchStats, draw_noise, log_prob, loss_and_grad};
use super::wrappers::{EnvSnapshot, ObsNormalizer, SharedNormalizer, TrainingEpisode, WrappedEnv, clip_action};

/// Everything needed to continue a run bit-identically.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BaselineCheckpoint {
    /// The run's configuration.
    pub config: BaselineConfig,
    /// Iterations completed.
    pub iteration: usize,
    /// Environment steps taken.
    pub timesteps: u64,
    /// Training wall time so far.
    pub wall_seconds: f64,
    /// Critic parameters (`Mlp` layout).
    pub critic: Vec<f32>,
    /// Actor parameters (the mean or the logits).
    pub actor: Vec<f32>,
    /// `actor_logstd` (empty for a categorical head).
    pub logstd: Vec<f32>,
    /// Adam state.
    pub optimizer: AgentOptimizer,
    /// The wrapped environments, one per `num_envs`.
    pub envs: Vec<EnvSnapshot>,
    /// The observations the next iteration starts from, `num_envs × obs_dim`.
    pub next_obs: Vec<f32>,
    /// The shared normalizer ([`Normalize::Shared`]; `None` otherwise).
    pub shared: Option<SharedNormalizer>,
}

/// What one iteration reports (CleanRL's TensorBoard scalars). The losses and KLs are those of
/// the last minibatch, as CleanRL logs them; `clipfrac` is the mean over all minibatches.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BaselineIterationMetrics {
    /// 1-based iteration just completed.
    pub iteration: usize,
    /// Environment steps so far (`global_step`).
    pub timesteps: u64,
    /// Training wall seconds so far (including before a resume).
    pub wall_seconds: f64,
    /// Learning rate used in this iteration.
    pub learning_rate: f64,
    /// Clipped surrogate loss.
    pub pg_loss: f64,
    /// Value loss.
    pub v_loss: f64,
    /// Policy entropy.
    pub entropy: f64,
    /// `mean(−log r)`.
    pub old_approx_kl: f64,
    /// `mean((r − 1) − log r)`.
    pub approx_kl: f64,
    /// Mean clip fraction.
    pub clipfrac: f64,
    /// Explained variance of the rollout values for the returns.
    pub explained_variance: f64,
    /// `exp(actor_logstd)` after the update, averaged over the action dimensions (`None` for a
    /// categorical head).
    pub action_std: Option<f64>,
    /// Epochs run (fewer than `update_epochs` after a `target_kl` break).
    pub epochs: usize,
    /// Stochastic training episodes that ended in this iteration (raw returns).
    pub episodes: Vec<TrainingEpisode>,
}

impl BaselineIterationMetrics {
    /// Mean raw return of the episodes that ended in this iteration.
    pub fn mean_episodic_return(&self) -> Option<f64> {
        let n = self.episodes.len();
        (n > 0).then(|| self.episodes.iter().map(|e| e.episodic_return).sum::<f64>() / n as f64)
    }
}

/// The rollout of one iteration, `t`-major.
#[derive(Clone, Debug, Default)]
struct Rollout {
    obs: Vec<f32>,
    actions: Vec<f32>,
    logp: Vec<f64>,
    values: Vec<f32>,
    rewards: Vec<f64>,
    dones: Vec<bool>,
}

impl Rollout {
    fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.logp.clear();
        self.values.clear();
        self.rewards.clear();
        self.dones.clear();
    }
}

/// Buffers of [`BaselineTrainer::deterministic_action`], reused from step to step.
#[derive(Clone, Debug, Default)]
pub struct PolicyScratch {
    mlp: MlpScratch,
    obs: Vec<f32>,
    out: Vec<f32>,
}

/// A CleanRL RPO/PPO run in progress.
#[derive(Debug)]
pub struct BaselineTrainer {
    config: BaselineConfig,
    plant: Box<dyn Plant>,
    /// The plant's action box (ClipAction of the deterministic policy); `None` when discrete.
    action_box: Option<(Vec<f32>, Vec<f32>)>,
    target_return: Option<f64>,
    agent: Agent,
    optimizer: AgentOptimizer,
    envs: Vec<WrappedEnv>,
    next_obs: Vec<f32>,
    /// SB3's VecNormalize over all the environments ([`Normalize::Shared`]).
    shared: Option<SharedNormalizer>,
    iteration: usize,
    timesteps: u64,
    wall_offset: f64,
    started: Instant,
    rollout: Rollout,
    minibatch: Minibatch,
    perm: Vec<usize>,
    scratch: MlpScratch,
    loss_scratch: LossScratch,
}

/// The config names the plant it runs on, and fits its action space.
fn check_plant(config: &BaselineConfig, plant: &dyn Plant) -> Result<(), Error> {
    if config.env_id != plant.id() {
        return Err(Error::Plant(format!(
            "the config is for {:?}, the plant is {:?}",
            config.env_id,
            plant.id()
        )));
    }
    config.validate_for(&config.env_id, &plant.action_space())
}

impl BaselineTrainer {
    /// A new run on the registered plant `config.env_id`.
    pub fn new(config: BaselineConfig) -> Result<Self, Error> {
        let plant = registry::make(&config.env_id)?;
        Self::with_plant(config, plant)
    }

    /// A new run on `plant` (a registered one, or the caller's own); `config.env_id` must be
    /// its id. Initial parameters from `Init`; the environments are reset in order from
    /// `Rollout` at `u64::MAX` (then, with the shared normalizer, their observations are its
    /// first batch).
    pub fn with_plant(config: BaselineConfig, plant: Box<dyn Plant>) -> Result<Self, Error> {
        config.validate()?;
        check_plant(&config, plant.as_ref())?;
        let head = Head::for_actions(&plant.action_space());
        let agent = Agent::new(plant.obs_dim(), head, &mut stream(config.seed, Stream::Init, 0));
        let optimizer = AgentOptimizer::new(&agent, config.learning_rate);
        let obs_dim = plant.obs_dim();
        let mut rng = stream(config.seed, Stream::Rollout, u64::MAX);
        let mut next_obs = vec![0.0f32; config.num_envs * obs_dim];
        let per_env = config.normalize == Normalize::Script;
        let envs = next_obs
            .chunks_exact_mut(obs_dim)
            .map(|obs| {
                let mut env = WrappedEnv::with_normalizers(plant.clone_box(), config.gamma, per_env);
                env.reset(&mut rng, obs);
                env
            })
            .collect();
        let shared = (config.normalize == Normalize::Shared).then(|| {
            let mut n = SharedNormalizer::new(obs_dim, config.num_envs);
            n.observe(&mut next_obs);
            n
        });
        Ok(Self::assemble(config, plant, agent, optimizer, envs, next_obs, shared))
    }

    fn assemble(
        config: BaselineConfig,
        plant: Box<dyn Plant>,
        agent: Agent,
        optimizer: AgentOptimizer,
        envs: Vec<WrappedEnv>,
        next_obs: Vec<f32>,
        shared: Option<SharedNormalizer>,
    ) -> Self {
        let action_box = match plant.action_space() {
            ActionSpace::Box { low, high } => Some((low, high)),
            ActionSpace::Discrete(_) => None,
        };
        BaselineTrainer {
            config,
            action_box,
            target_return: registry::target_return(plant.as_ref()),
            plant,
            agent,
            optimizer,
            envs,
            next_obs,
            shared,
            iteration: 0,
            timesteps: 0,
            wall_offset: 0.0,
            started: Instant::now(),
            rollout: Rollout::default(),
            minibatch: Minibatch::default(),
            perm: Vec::new(),
            scratch: MlpScratch::new(),
            loss_scratch: LossScratch::default(),
        }
    }

    /// Continues a run from a checkpoint, on the registered plant its config names.
    pub fn from_checkpoint(cp: BaselineCheckpoint) -> Result<Self, Error> {
        let plant = registry::make(&cp.config.env_id)?;
        Self::from_checkpoint_with_plant(cp, plant)
    }

    /// [`BaselineTrainer::from_checkpoint`] on the caller's own plant. Every size is checked against
    /// the plant and the config (a damaged file, or one from another plant or build, is an error
    /// naming the part, never a panic further down).
    pub fn from_checkpoint_with_plant(cp: BaselineCheckpoint, plant: Box<dyn Plant>) -> Result<Self, Error> {
        cp.config.validate()?;
        check_plant(&cp.config, plant.as_ref())?;
        if cp.iteration > cp.config.num_iterations() || cp.timesteps != (cp.iteration * cp.config.batch_size()) as u64 {
            return Err(Error::Checkpoint(
                "checkpoint: iteration and timesteps do not match the configuration".into(),
            ));
        }
        let obs_dim = plant.obs_dim();
        let head = Head::for_actions(&plant.action_space());
        let agent = Agent::from_params(obs_dim, head, &cp.critic, &cp.actor, &cp.logstd)?;
        cp.optimizer.check(&agent)?;
        if cp.envs.len() != cp.config.num_envs {
            return Err(Error::Checkpoint(format!(
                "checkpoint: {} environments, the config runs {}",
                cp.envs.len(),
                cp.config.num_envs
            )));
        }
        if cp.next_obs.len() != cp.config.num_envs * obs_dim {
            return Err(Error::Checkpoint(format!(
                "checkpoint next observations: {} values, {} environments of {} observations need {}",
                cp.next_obs.len(),
                cp.config.num_envs,
                obs_dim,
                cp.config.num_envs * obs_dim
            )));
        }
        match (cp.config.normalize, &cp.shared) {
            (Normalize::Shared, Some(n)) => n
                .check(obs_dim, cp.config.num_envs)
                .map_err(|m| Error::Checkpoint(format!("checkpoint {m}")))?,
            (Normalize::Shared, None) => {
                return Err(Error::Checkpoint(
                    "checkpoint: the config normalizes with shared statistics, the checkpoint has none".into(),
                ));
            }
            (_, Some(_)) => {
                return Err(Error::Checkpoint(
                    "checkpoint: shared normalizer statistics, but the config does not normalize with them".into(),
                ));
            }
            (_, None) => {}
        }
        let per_env = cp.config.normalize == Normalize::Script;
        let envs = cp
            .envs
            .into_iter()
            .enumerate()
            .map(|(e, s)| {
                WrappedEnv::from_snapshot(plant.clone_box(), s, cp.config.gamma, per_env)
                    .map_err(|m| Error::Checkpoint(format!("environment {e}: {m}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut t = Self::assemble(cp.config, plant, agent, cp.optimizer, envs, cp.next_obs, cp.shared);
        t.iteration = cp.iteration;
        t.timesteps = cp.timesteps;
        t.wall_offset = cp.wall_seconds;
        Ok(t)
    }

    /// The state after the iterations run so far.
    pub fn checkpoint(&self) -> BaselineCheckpoint {
        BaselineCheckpoint {
            config: self.config.clone(),
            iteration: self.iteration,
            timesteps: self.timesteps,
            wall_seconds: self.wall_seconds(),
            critic: self.agent.critic().params().to_vec(),
            actor: self.agent.actor().params().to_vec(),
            logstd: self.agent.logstd().to_vec(),
            optimizer: self.optimizer.clone(),
            envs: self.envs.iter().map(WrappedEnv::snapshot).collect(),
            next_obs: self.next_obs.clone(),
            shared: self.shared.clone(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &BaselineConfig {
        &self.config
    }

    /// The networks.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// The observation statistics the policy was trained with (frozen for evaluation): the
    /// first environment's with CleanRL's normalization on a box plant, the shared ones with
    /// [`Normalize::Shared`]; `None` where the policy sees raw observations (a discrete plant
    /// with the script's stack, or [`Normalize::Off`]).
    pub fn obs_normalizer(&self) -> Option<&ObsNormalizer> {
        match &self.shared {
            Some(n) => Some(&n.obs),
            None => self.envs.first().and_then(WrappedEnv::obs_normalizer),
        }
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

    /// True when all `num_iterations` ran.
    pub fn finished(&self) -> bool {
        self.iteration >= self.config.num_iterations()
    }

    /// The plant it trains on, as the shared evaluation protocol drives it.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The return the "first reach" figures measure (see [`registry::target_return`]).
    pub fn target_return(&self) -> Option<f64> {
        self.target_return
    }

    /// The actor's outputs (a box's means before clipping, or the categorical logits) for the
    /// raw observation `raw_obs`, which is first normalized as the run normalizes what its
    /// networks see (statistics frozen): what [`Self::deterministic_action`] acts on.
    pub fn actor_outputs<'s>(&self, raw_obs: &[f32], scratch: &'s mut PolicyScratch) -> &'s [f32] {
        let PolicyScratch { mlp, obs, out } = scratch;
        out.resize(self.agent.head().actor_outputs(), 0.0);
        let seen: &[f32] = match self.obs_normalizer() {
            Some(norm) => {
                obs.resize(raw_obs.len(), 0.0);
                norm.apply(raw_obs, obs);
                obs
            }
            None => raw_obs,
        };
        self.agent.actor_outputs(seen, out, mlp);
        out
    }

    /// The deterministic action for a raw observation, into `action` (the plant's action
    /// width), on the observation normalized with the current (frozen) statistics where the run
    /// normalizes ([`BaselineTrainer::obs_normalizer`]), else on the raw one. Box: the actor mean,
    /// clipped to the box as ClipAction would. Discrete: the most probable action (`argmax` of
    /// the logits), as `[i as f32]`.
    pub fn deterministic_action(&self, raw_obs: &[f32], action: &mut [f32], scratch: &mut PolicyScratch) {
        let out = self.actor_outputs(raw_obs, scratch);
        match &self.action_box {
            Some((low, high)) => clip_action(out, low, high, action),
            None => action[0] = categorical::argmax(out) as f32,
        }
    }

    /// Runs the deterministic policy for one full episode from each start state, the protocol
    /// of `rollout::evaluate` (so returns compare with the trees'). The statistics stay frozen.
    pub fn evaluate(&self, starts: &[PlantState], gamma: f64) -> Evaluation {
        let mut scratch = PolicyScratch::default();
        crate::sim::rollout::evaluate_with(self.plant.as_ref(), starts, gamma, |obs, action| {
            self.deterministic_action(obs, action, &mut scratch);
        })
    }

    /// Runs one iteration. Returns `None` when the run is finished (nothing was done).
    pub fn step(&mut self) -> Option<BaselineIterationMetrics> {
        if self.finished() {
            return None;
        }
        let k = self.iteration + 1;
        let lr = self.config.learning_rate_at(k);
        self.optimizer.set_lr(lr);

        let episodes = self.collect(k);
        let (advantages, returns) = self.advantages_and_returns();
        let (last, clipfrac, epochs) = self.update(k, &advantages, &returns);

        self.iteration = k;
        self.timesteps += self.config.batch_size() as u64;
        let logstd = self.agent.logstd();
        let action_std =
            (!logstd.is_empty()).then(|| logstd.iter().map(|s| f64::from(*s).exp()).sum::<f64>() / logstd.len() as f64);
        Some(BaselineIterationMetrics {
            iteration: k,
            timesteps: self.timesteps,
            wall_seconds: self.wall_seconds(),
            learning_rate: lr,
            pg_loss: last.pg_loss,
            v_loss: last.v_loss,
            entropy: last.entropy,
            old_approx_kl: last.old_approx_kl,
            approx_kl: last.approx_kl,
            clipfrac,
            explained_variance: explained_variance(&self.rollout.values, &returns),
            action_std,
            epochs,
            episodes,
        })
    }

    /// The rollout of iteration `k`; returns the training episodes that ended in it. Each step
    /// acts in every environment in turn (`t`-major storage, `index = t·num_envs + e`).
    fn collect(&mut self, k: usize) -> Vec<TrainingEpisode> {
        let mut rng = stream(self.config.seed, Stream::Rollout, k as u64);
        let head = self.agent.head();
        let obs_dim = self.plant.obs_dim();
        let n_envs = self.envs.len();
        let logstd = self.agent.logstd().to_vec();
        let std: Vec<f64> = logstd.iter().map(|s| f64::from(*s).exp()).collect();
        let mut out = vec![0.0f32; head.actor_outputs()];
        let mut action = vec![0.0f32; head.action_width()];
        let mut logp_all = vec![0.0f64; head.actor_outputs()];
        let mut obs = vec![0.0f32; obs_dim];
        let mut episodes = Vec::new();
        let r = &mut self.rollout;
        r.clear();
        for step in 0..self.config.num_steps {
            // CleanRL's `global_step += num_envs` before the step: every episode that ends in
            // it is logged at the same step count.
            let global_step = self.timesteps + ((step + 1) * n_envs) as u64;
            for (env, next) in self.envs.iter_mut().zip(self.next_obs.chunks_exact_mut(obs_dim)) {
                obs.copy_from_slice(next);
                self.agent.actor_outputs(&obs, &mut out, &mut self.scratch);
                let value = self.agent.value(&obs, &mut self.scratch);
                let logp = match head {
                    Head::Gaussian { .. } => {
                        for ((a, m), s) in action.iter_mut().zip(&out).zip(&std) {
                            *a = (f64::from(*m) + s * standard_normal(&mut rng)) as f32;
                        }
                        log_prob(&action, &out, &logstd)
                    }
                    Head::Categorical { .. } => {
                        categorical::log_softmax(&out, &mut logp_all);
                        let i = categorical::sample(&logp_all, &mut rng);
                        action[0] = i as f32;
                        logp_all[i]
                    }
                };
                let s = env.step(&action, &mut rng, next);
                if let Some((episodic_return, length)) = s.episode {
                    episodes.push(TrainingEpisode {
                        global_step,
                        episodic_return,
                        length,
                    });
                }
                r.obs.extend_from_slice(&obs);
                r.actions.extend_from_slice(&action);
                r.logp.push(logp);
                r.values.push(value);
                r.rewards.push(s.reward);
                r.dones.push(s.done());
            }
            // VecNormalize sees the step's batch at once: every environment's next observation
            // (the reset one after a done) and reward.
            if let Some(n) = &mut self.shared {
                let from = r.rewards.len() - n_envs;
                n.observe(&mut self.next_obs);
                n.rewards(&mut r.rewards[from..], &r.dones[from..], self.config.gamma);
            }
        }
        episodes
    }

    /// GAE with CleanRL's bootstrap `V(next_obs)·(1 − next_done)` per environment (the mask
    /// comes from its last `done`), rounded to f32 like torch's buffers; `returns = A + V`.
    fn advantages_and_returns(&mut self) -> (Vec<f32>, Vec<f32>) {
        let obs_dim = self.plant.obs_dim();
        let bootstrap: Vec<f64> = self
            .next_obs
            .chunks_exact(obs_dim)
            .map(|obs| f64::from(self.agent.value(obs, &mut self.scratch)))
            .collect();
        let r = &self.rollout;
        let values: Vec<f64> = r.values.iter().map(|v| f64::from(*v)).collect();
        let adv = gae::advantages(
            &r.rewards,
            &values,
            &r.dones,
            &bootstrap,
            self.envs.len(),
            self.config.gamma,
            self.config.gae_lambda,
        );
        let adv: Vec<f32> = adv.iter().map(|a| *a as f32).collect();
        let returns = adv.iter().zip(&r.values).map(|(a, v)| a + v).collect();
        (adv, returns)
    }

    /// The epochs of iteration `k`. Returns the last minibatch's statistics, the mean clip
    /// fraction and the epochs run.
    fn update(&mut self, k: usize, advantages: &[f32], returns: &[f32]) -> (MinibatchStats, f64, usize) {
        let cfg = &self.config;
        let coefs = LossCoefs {
            clip_coef: cfg.clip_coef,
            clip_vloss: cfg.clip_vloss,
            ent_coef: cfg.ent_coef,
            vf_coef: cfg.vf_coef,
            norm_adv: cfg.norm_adv,
        };
        let alpha = cfg.noise_alpha();
        let (mb_size, max_norm, target_kl) = (cfg.minibatch_size(), cfg.max_grad_norm as f32, cfg.target_kl);
        let mut shuffle_rng = stream(cfg.seed, Stream::PolicyShuffle, k as u64);
        let mut noise_rng = stream(cfg.seed, Stream::RpoNoise, k as u64);
        let r = &self.rollout;
        let (obs_dim, head) = (self.plant.obs_dim(), self.agent.head());
        let width = head.action_width();
        // The RPO noise perturbs a Gaussian mean; a categorical head has none to perturb.
        let noise_width = match head {
            Head::Gaussian { dim } => dim,
            Head::Categorical { .. } => 0,
        };
        // np.arange once per iteration, shuffled in place every epoch.
        self.perm.clear();
        self.perm.extend(0..r.logp.len());
        let (mut last, mut clipfrac_sum, mut minibatches, mut epochs) =
            (MinibatchStats::default(), 0.0, 0usize, 0usize);
        for _ in 0..cfg.update_epochs {
            epochs += 1;
            shuffle(&mut self.perm, &mut shuffle_rng);
            for idx in self.perm.chunks(mb_size) {
                let mb = &mut self.minibatch;
                mb.clear();
                for &i in idx {
                    mb.obs.extend_from_slice(&r.obs[i * obs_dim..(i + 1) * obs_dim]);
                    mb.actions.extend_from_slice(&r.actions[i * width..(i + 1) * width]);
                    mb.old_logp.push(r.logp[i]);
                    mb.advantages.push(advantages[i]);
                    mb.returns.push(returns[i]);
                    mb.values.push(r.values[i]);
                }
                mb.noise.resize(idx.len() * noise_width, 0.0);
                draw_noise(alpha, &mut noise_rng, &mut mb.noise);
                last = loss_and_grad(&mut self.agent, mb, &coefs, &mut self.loss_scratch);
                self.agent.clip_grad_norm(max_norm);
                self.optimizer.step(&mut self.agent);
                clipfrac_sum += last.clipfrac;
                minibatches += 1;
            }
            if target_kl.is_some_and(|t| last.approx_kl > t) {
                break;
            }
        }
        let clipfrac = if minibatches == 0 {
            0.0
        } else {
            clipfrac_sum / minibatches as f64
        };
        (last, clipfrac, epochs)
    }
}
