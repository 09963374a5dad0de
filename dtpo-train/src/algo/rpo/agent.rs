//! CleanRL's continuous-action `Agent`: a critic and an actor mean (separate 3-64-64 tanh
//! networks) and a state-independent log-std, plus the one Adam over all of them.

use crate::mlp::{Adam, AdamVariant, CLEANRL_EPS, Mlp, MlpScratch, clip_grad_norm_many};
use rand_core::Rng;
use serde::{Deserialize, Serialize};

use super::wrappers::OBS_DIM;

/// Action width of Pendulum.
pub const ACT_DIM: usize = 1;
/// Hidden widths of both networks.
pub const HIDDEN: [usize; 2] = [64, 64];
/// `layer_init`'s hidden-layer gain.
pub const HIDDEN_GAIN: f64 = core::f64::consts::SQRT_2;
/// `layer_init`'s gain on the critic's output layer.
pub const CRITIC_OUTPUT_GAIN: f64 = 1.0;
/// `layer_init`'s gain on the actor's output layer (near-zero initial means).
pub const ACTOR_OUTPUT_GAIN: f64 = 0.01;

/// `[OBS_DIM, 64, 64, out]`.
pub fn network_sizes(out: usize) -> Vec<usize> {
    let mut s = vec![OBS_DIM];
    s.extend_from_slice(&HIDDEN);
    s.push(out);
    s
}

/// The networks and the log-std, with their gradient accumulators.
#[derive(Clone, Debug)]
pub struct Agent {
    critic: Mlp,
    actor: Mlp,
    logstd: Vec<f32>,
    logstd_grad: Vec<f32>,
}

impl Agent {
    /// CleanRL's init: the critic is built (and drawn) first, then the actor mean; log-std 0.
    pub fn new<R: Rng + ?Sized>(rng: &mut R) -> Self {
        let critic = Mlp::new_orthogonal(&network_sizes(1), HIDDEN_GAIN, CRITIC_OUTPUT_GAIN, rng);
        let actor = Mlp::new_orthogonal(&network_sizes(ACT_DIM), HIDDEN_GAIN, ACTOR_OUTPUT_GAIN, rng);
        Agent {
            critic,
            actor,
            logstd: vec![0.0; ACT_DIM],
            logstd_grad: vec![0.0; ACT_DIM],
        }
    }

    /// From stored parameters; errors on a length mismatch.
    pub fn from_params(critic: &[f32], actor: &[f32], logstd: &[f32]) -> Result<Self, String> {
        let c = Mlp::zeros(&network_sizes(1));
        let a = Mlp::zeros(&network_sizes(ACT_DIM));
        if critic.len() != c.num_params() || actor.len() != a.num_params() || logstd.len() != ACT_DIM {
            return Err(format!(
                "checkpoint: expected {} critic, {} actor and {ACT_DIM} log-std parameters, got {}, {} and {}",
                c.num_params(),
                a.num_params(),
                critic.len(),
                actor.len(),
                logstd.len()
            ));
        }
        Ok(Agent {
            critic: Mlp::from_params(&network_sizes(1), critic),
            actor: Mlp::from_params(&network_sizes(ACT_DIM), actor),
            logstd: logstd.to_vec(),
            logstd_grad: vec![0.0; ACT_DIM],
        })
    }

    /// The critic `V(obs)`.
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// The actor mean network.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// `actor_logstd`.
    pub fn logstd(&self) -> &[f32] {
        &self.logstd
    }

    /// `actor_logstd`, mutable (tests, finite differences).
    pub fn logstd_mut(&mut self) -> &mut [f32] {
        &mut self.logstd
    }

    /// The accumulated gradient of `actor_logstd`.
    pub fn logstd_grad(&self) -> &[f32] {
        &self.logstd_grad
    }

    /// The three parameter groups (critic, actor, log-std), mutable.
    pub fn params_mut(&mut self) -> (&mut Mlp, &mut Mlp, &mut [f32]) {
        (&mut self.critic, &mut self.actor, &mut self.logstd)
    }

    /// Mean action and value of one normalized observation (rollout; batch of one).
    pub fn act_and_value(&self, obs: &[f32; OBS_DIM], scratch: &mut MlpScratch) -> ([f32; ACT_DIM], f32) {
        let mut mean = [0.0f32; ACT_DIM];
        let mut value = [0.0f32];
        self.actor.forward(obs, &mut mean, scratch);
        self.critic.forward(obs, &mut value, scratch);
        (mean, value[0])
    }

    /// `V(obs)` of one normalized observation.
    pub fn value(&self, obs: &[f32; OBS_DIM], scratch: &mut MlpScratch) -> f32 {
        let mut value = [0.0f32];
        self.critic.forward(obs, &mut value, scratch);
        value[0]
    }

    /// The deterministic action (the actor mean) of one normalized observation.
    pub fn mean_action(&self, obs: &[f32; OBS_DIM], scratch: &mut MlpScratch) -> [f32; ACT_DIM] {
        let mut mean = [0.0f32; ACT_DIM];
        self.actor.forward(obs, &mut mean, scratch);
        mean
    }

    /// Zero every gradient accumulator.
    pub fn zero_grad(&mut self) {
        self.critic.zero_grad();
        self.actor.zero_grad();
        self.logstd_grad.fill(0.0);
    }

    /// Training forward passes on a minibatch (kept for [`Agent::backward`]).
    pub(crate) fn forward_train(&mut self, obs: &[f32], mean: &mut [f32], value: &mut [f32]) {
        self.actor.forward_train(obs, mean);
        self.critic.forward_train(obs, value);
    }

    /// Backward passes of the last [`Agent::forward_train`], plus the log-std gradient.
    pub(crate) fn backward(&mut self, d_mean: &[f32], d_value: &[f32], d_logstd: &[f64]) {
        self.actor.backward(d_mean);
        self.critic.backward(d_value);
        for (g, d) in self.logstd_grad.iter_mut().zip(d_logstd) {
            *g += *d as f32;
        }
    }

    /// torch `clip_grad_norm_(agent.parameters(), max_norm)`: one global norm over all
    /// three groups. Returns the norm before clipping.
    pub fn clip_grad_norm(&mut self, max_norm: f32) -> f32 {
        let Agent {
            critic,
            actor,
            logstd_grad,
            ..
        } = self;
        clip_grad_norm_many(&mut [critic.grads_mut(), actor.grads_mut(), logstd_grad], max_norm)
    }
}

/// The single torch Adam over all parameters, kept as one state per group (Adam is
/// element-wise and every group takes the same steps, so this is the same optimizer).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct AgentOptimizer {
    /// Critic moments.
    pub critic: Adam,
    /// Actor moments.
    pub actor: Adam,
    /// Log-std moments.
    pub logstd: Adam,
}

impl AgentOptimizer {
    /// `optim.Adam(agent.parameters(), lr, eps=1e-5)`.
    pub fn new(agent: &Agent, lr: f64) -> Self {
        let adam = |n| Adam::new(n, lr, CLEANRL_EPS, AdamVariant::Torch);
        AgentOptimizer {
            critic: adam(agent.critic.num_params()),
            actor: adam(agent.actor.num_params()),
            logstd: adam(ACT_DIM),
        }
    }

    /// Errors unless the states are sized for `agent` and have taken the same steps.
    pub fn check(&self, agent: &Agent) -> Result<(), String> {
        let sized = self.critic.num_params() == agent.critic.num_params()
            && self.actor.num_params() == agent.actor.num_params()
            && self.logstd.num_params() == ACT_DIM;
        let in_step =
            self.critic.step_count() == self.actor.step_count() && self.actor.step_count() == self.logstd.step_count();
        if sized && in_step {
            Ok(())
        } else {
            Err("checkpoint: optimizer state does not match the networks".into())
        }
    }

    /// `param_groups[0]["lr"] = lr`.
    pub fn set_lr(&mut self, lr: f64) {
        self.critic.set_lr(lr);
        self.actor.set_lr(lr);
        self.logstd.set_lr(lr);
    }

    /// The current learning rate.
    pub fn lr(&self) -> f64 {
        self.actor.lr()
    }

    /// One step of every group from the accumulated gradients.
    pub fn step(&mut self, agent: &mut Agent) {
        let (p, g) = agent.critic.params_and_grads_mut();
        self.critic.step(p, g);
        let (p, g) = agent.actor.params_and_grads_mut();
        self.actor.step(p, g);
        self.logstd.step(&mut agent.logstd, &agent.logstd_grad);
    }
}
