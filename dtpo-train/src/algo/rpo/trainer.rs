//! The CleanRL training loop, one 2048-step iteration at a time, with checkpoints.
//!
//! Iteration `k` (1-based, as CleanRL counts): set the annealed learning rate → roll out
//! `num_steps` steps with `a ~ N(μ(s), σ)` (no noise), storing the unclipped `a`, `logp(a)`
//! and `V(s)` → bootstrap with `V(next_obs)` → GAE → `R = A + V` → `update_epochs` epochs of
//! shuffled minibatches (RPO noise on every forward) with a joint gradient-norm clip and one
//! Adam step each → optional `target_kl` break after an epoch.
//!
//! Randomness comes from `rng::stream(seed, …, k)`: `Rollout` (action noise and resets),
//! `PolicyShuffle` and `RpoNoise`; the initial reset uses `Rollout` at `u64::MAX` and the
//! initial parameters `Init`. So a checkpoint needs no generator state, only the parameters,
//! Adam, the wrapper statistics and the environment.

use std::time::Instant;

use crate::gae;
use crate::mlp::init::shuffle;
use crate::mlp::{MlpScratch, explained_variance};
use crate::plant::{EnvPlant, Plant, PlantState};
use crate::rng::{Stream, stream};
use crate::rollout::Evaluation;
use dtpo_core::env::Pendulum;
use dtpo_core::gaussian::standard_normal;
use serde::{Deserialize, Serialize};

use super::agent::{ACT_DIM, Agent, AgentOptimizer};
use super::config::RpoConfig;
use super::loss::{LossCoefs, LossScratch, Minibatch, MinibatchStats, draw_noise, log_prob, loss_and_grad};
use super::wrappers::{EnvSnapshot, NormalizedPendulum, OBS_DIM, ObsNormalizer, TrainingEpisode, clip_action};

/// Everything needed to continue a run bit-identically.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RpoCheckpoint {
    /// The run's configuration.
    pub config: RpoConfig,
    /// Iterations completed.
    pub iteration: usize,
    /// Environment steps taken.
    pub timesteps: u64,
    /// Training wall time so far.
    pub wall_seconds: f64,
    /// Critic parameters (`Mlp` layout).
    pub critic: Vec<f32>,
    /// Actor-mean parameters.
    pub actor: Vec<f32>,
    /// `actor_logstd`.
    pub logstd: Vec<f32>,
    /// Adam state.
    pub optimizer: AgentOptimizer,
    /// The wrapped environment.
    pub env: EnvSnapshot,
    /// The normalized observation the next iteration starts from.
    pub next_obs: [f32; OBS_DIM],
}

/// What one iteration reports (CleanRL's TensorBoard scalars). The losses and KLs are those of
/// the last minibatch, as CleanRL logs them; `clipfrac` is the mean over all minibatches.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RpoIterationMetrics {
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
    /// `exp(actor_logstd)` after the update.
    pub action_std: f64,
    /// Epochs run (fewer than `update_epochs` after a `target_kl` break).
    pub epochs: usize,
    /// Stochastic training episodes that ended in this iteration (raw returns).
    pub episodes: Vec<TrainingEpisode>,
}

impl RpoIterationMetrics {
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

/// A CleanRL RPO/PPO run in progress.
#[derive(Debug)]
pub struct RpoTrainer {
    config: RpoConfig,
    agent: Agent,
    optimizer: AgentOptimizer,
    env: NormalizedPendulum,
    next_obs: [f32; OBS_DIM],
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

impl RpoTrainer {
    /// A new run: initial parameters from `Init`, first reset from `Rollout` at `u64::MAX`.
    pub fn new(config: RpoConfig) -> Result<Self, String> {
        config.validate()?;
        let agent = Agent::new(&mut stream(config.seed, Stream::Init, 0));
        let optimizer = AgentOptimizer::new(&agent, config.learning_rate);
        let mut env = NormalizedPendulum::new(config.gamma);
        let next_obs = env.reset(&mut stream(config.seed, Stream::Rollout, u64::MAX));
        Ok(Self::assemble(config, agent, optimizer, env, next_obs))
    }

    fn assemble(
        config: RpoConfig,
        agent: Agent,
        optimizer: AgentOptimizer,
        env: NormalizedPendulum,
        next_obs: [f32; OBS_DIM],
    ) -> Self {
        RpoTrainer {
            config,
            agent,
            optimizer,
            env,
            next_obs,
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

    /// Continues a run from a checkpoint.
    pub fn from_checkpoint(cp: RpoCheckpoint) -> Result<Self, String> {
        cp.config.validate()?;
        if cp.iteration > cp.config.num_iterations() || cp.timesteps != (cp.iteration * cp.config.batch_size()) as u64 {
            return Err("checkpoint: iteration and timesteps do not match the configuration".into());
        }
        let agent = Agent::from_params(&cp.critic, &cp.actor, &cp.logstd)?;
        cp.optimizer.check(&agent)?;
        let env = NormalizedPendulum::from_snapshot(cp.env, cp.config.gamma)?;
        let mut t = Self::assemble(cp.config, agent, cp.optimizer, env, cp.next_obs);
        t.iteration = cp.iteration;
        t.timesteps = cp.timesteps;
        t.wall_offset = cp.wall_seconds;
        Ok(t)
    }

    /// The state after the iterations run so far.
    pub fn checkpoint(&self) -> RpoCheckpoint {
        RpoCheckpoint {
            config: self.config.clone(),
            iteration: self.iteration,
            timesteps: self.timesteps,
            wall_seconds: self.wall_seconds(),
            critic: self.agent.critic().params().to_vec(),
            actor: self.agent.actor().params().to_vec(),
            logstd: self.agent.logstd().to_vec(),
            optimizer: self.optimizer.clone(),
            env: self.env.snapshot(),
            next_obs: self.next_obs,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &RpoConfig {
        &self.config
    }

    /// The networks.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// The observation statistics the policy was trained with (frozen for evaluation).
    pub fn obs_normalizer(&self) -> &ObsNormalizer {
        self.env.obs_normalizer()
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

    /// The deterministic torque for a raw Pendulum observation: the actor mean on the
    /// observation normalized with the current (frozen) statistics, clipped to ±2 as
    /// ClipAction would.
    pub fn deterministic_torque(&self, raw_obs: [f32; OBS_DIM], scratch: &mut MlpScratch) -> f32 {
        let obs = self.env.obs_normalizer().apply(raw_obs);
        clip_action(self.agent.mean_action(&obs, scratch)[0])
    }

    /// Flies the deterministic policy for one full episode from each start state with
    /// dtpo-core's Pendulum, the protocol of `rollout::evaluate`. The statistics stay frozen.
    pub fn evaluate(&self, starts: &[PlantState], gamma: f64) -> Evaluation {
        let mut scratch = MlpScratch::new();
        let plant = EnvPlant::new(Pendulum::default());
        crate::rollout::evaluate_with(&plant, starts, gamma, |obs, action| {
            let obs: [f32; OBS_DIM] = obs.try_into().expect("Pendulum observations");
            action[0] = self.deterministic_torque(obs, &mut scratch);
        })
    }

    /// The plant it trains on, as the shared evaluation protocol drives it.
    pub fn plant(&self) -> Box<dyn Plant> {
        EnvPlant::boxed(Pendulum::default())
    }

    /// Runs one iteration. Returns `None` when the run is finished (nothing was done).
    pub fn step(&mut self) -> Option<RpoIterationMetrics> {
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
        Some(RpoIterationMetrics {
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
            action_std: f64::from(self.agent.logstd()[0]).exp(),
            epochs,
            episodes,
        })
    }

    /// The rollout of iteration `k`; returns the training episodes that ended in it.
    fn collect(&mut self, k: usize) -> Vec<TrainingEpisode> {
        let mut rng = stream(self.config.seed, Stream::Rollout, k as u64);
        let mut logstd = [0.0f32; ACT_DIM];
        logstd.copy_from_slice(self.agent.logstd());
        let std = logstd.map(|s| f64::from(s).exp());
        let mut episodes = Vec::new();
        let r = &mut self.rollout;
        r.clear();
        for step in 0..self.config.num_steps {
            let obs = self.next_obs;
            let (mean, value) = self.agent.act_and_value(&obs, &mut self.scratch);
            let mut action = [0.0f32; ACT_DIM];
            for d in 0..ACT_DIM {
                action[d] = (f64::from(mean[d]) + std[d] * standard_normal(&mut rng)) as f32;
            }
            let logp = log_prob(&action, &mean, &logstd);
            let s = self.env.step(action[0], &mut rng);
            if let Some((episodic_return, length)) = s.episode {
                episodes.push(TrainingEpisode {
                    global_step: self.timesteps + step as u64 + 1,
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
            self.next_obs = s.obs;
        }
        episodes
    }

    /// GAE with CleanRL's bootstrap `V(next_obs)·(1 − next_done)` (the mask comes from the last
    /// `done`), rounded to f32 like torch's buffers; `returns = A + V`.
    fn advantages_and_returns(&mut self) -> (Vec<f32>, Vec<f32>) {
        let bootstrap = f64::from(self.agent.value(&self.next_obs, &mut self.scratch));
        let r = &self.rollout;
        let values: Vec<f64> = r.values.iter().map(|v| f64::from(*v)).collect();
        let adv = gae::advantages(
            &r.rewards,
            &values,
            &r.dones,
            &[bootstrap],
            1,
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
                    mb.obs.extend_from_slice(&r.obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
                    mb.actions.extend_from_slice(&r.actions[i * ACT_DIM..(i + 1) * ACT_DIM]);
                    mb.old_logp.push(r.logp[i]);
                    mb.advantages.push(advantages[i]);
                    mb.returns.push(returns[i]);
                    mb.values.push(r.values[i]);
                }
                mb.noise.resize(idx.len() * ACT_DIM, 0.0);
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
