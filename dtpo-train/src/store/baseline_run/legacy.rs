//! The RPO/PPO checkpoint of format 4 (before `BaselineConfig::normalize` and the shared
//! normalizer), read and upgraded: postcard is positional, so the old shape is spelt out.

use crate::algo::baselines::{AgentOptimizer, BaselineCheckpoint, BaselineConfig, EnvSnapshot, Normalize, Variant};
use serde::Deserialize;

/// `BaselineConfig` of format 4: the same fields, without `normalize`.
#[derive(Deserialize)]
pub(super) struct ConfigV4 {
    variant: Variant,
    env_id: String,
    total_timesteps: u64,
    learning_rate: f64,
    num_envs: usize,
    num_steps: usize,
    anneal_lr: bool,
    gamma: f64,
    gae_lambda: f64,
    num_minibatches: usize,
    update_epochs: usize,
    norm_adv: bool,
    clip_coef: f64,
    clip_vloss: bool,
    ent_coef: f64,
    vf_coef: f64,
    max_grad_norm: f64,
    target_kl: Option<f64>,
    rpo_alpha: f64,
    seed: u64,
}

/// `BaselineCheckpoint` of format 4: without the shared normalizer.
#[derive(Deserialize)]
pub(super) struct CheckpointV4 {
    config: ConfigV4,
    iteration: usize,
    timesteps: u64,
    wall_seconds: f64,
    critic: Vec<f32>,
    actor: Vec<f32>,
    logstd: Vec<f32>,
    optimizer: AgentOptimizer,
    envs: Vec<EnvSnapshot>,
    next_obs: Vec<f32>,
}

impl From<ConfigV4> for BaselineConfig {
    fn from(c: ConfigV4) -> Self {
        BaselineConfig {
            variant: c.variant,
            env_id: c.env_id,
            total_timesteps: c.total_timesteps,
            learning_rate: c.learning_rate,
            num_envs: c.num_envs,
            num_steps: c.num_steps,
            anneal_lr: c.anneal_lr,
            gamma: c.gamma,
            gae_lambda: c.gae_lambda,
            num_minibatches: c.num_minibatches,
            update_epochs: c.update_epochs,
            norm_adv: c.norm_adv,
            clip_coef: c.clip_coef,
            clip_vloss: c.clip_vloss,
            ent_coef: c.ent_coef,
            vf_coef: c.vf_coef,
            max_grad_norm: c.max_grad_norm,
            target_kl: c.target_kl,
            rpo_alpha: c.rpo_alpha,
            seed: c.seed,
            normalize: Normalize::Script,
        }
    }
}

impl From<CheckpointV4> for BaselineCheckpoint {
    fn from(c: CheckpointV4) -> Self {
        BaselineCheckpoint {
            config: c.config.into(),
            iteration: c.iteration,
            timesteps: c.timesteps,
            wall_seconds: c.wall_seconds,
            critic: c.critic,
            actor: c.actor,
            logstd: c.logstd,
            optimizer: c.optimizer,
            envs: c.envs,
            next_obs: c.next_obs,
            shared: None,
        }
    }
}
