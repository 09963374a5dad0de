//! CleanRL's `Agent`s: a critic and an actor (separate obs-64-64 tanh networks), with either a
//! Gaussian head (the continuous scripts: the actor is the action mean, plus a state-independent
//! log-std per action dimension) or a categorical one (`ppo.py`: the actor's outputs are the
//! logits of the `n` actions), and the one Adam over all of them.

use crate::error::Error;
use crate::learn::mlp::{Adam, AdamVariant, CLEANRL_EPS, Mlp, MlpScratch, clip_grad_norm_many};
use dtpo_core::env::ActionSpace;
use rand_core::Rng;
use serde::{Deserialize, Serialize};

/// Hidden widths of both networks.
pub const HIDDEN: [usize; 2] = [64, 64];
/// `layer_init`'s hidden-layer gain.
pub const HIDDEN_GAIN: f64 = core::f64::consts::SQRT_2;
/// `layer_init`'s gain on the critic's output layer.
pub const CRITIC_OUTPUT_GAIN: f64 = 1.0;
/// `layer_init`'s gain on the actor's output layer (near-zero initial means, or near-uniform
/// initial action probabilities).
pub const ACTOR_OUTPUT_GAIN: f64 = 0.01;

/// What the actor's outputs mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Head {
    /// `N(actor(s), diag exp(logstd)²)` over `dim` real action values.
    Gaussian {
        /// Action dimensions.
        dim: usize,
    },
    /// `Categorical(logits = actor(s))` over `n` actions.
    Categorical {
        /// Number of actions.
        n: usize,
    },
}

impl Head {
    /// The head CleanRL's scripts give a plant with these actions.
    pub fn for_actions(actions: &ActionSpace<Vec<f32>>) -> Self {
        match actions {
            ActionSpace::Box { low, .. } => Head::Gaussian { dim: low.len() },
            ActionSpace::Discrete(n) => Head::Categorical { n: *n as usize },
        }
    }

    /// Actor outputs: the mean's dimensions or the logits.
    pub fn actor_outputs(&self) -> usize {
        match *self {
            Head::Gaussian { dim } => dim,
            Head::Categorical { n } => n,
        }
    }

    /// Values per stored action: the action's dimensions, or 1 (the index as `f32`).
    pub fn action_width(&self) -> usize {
        match *self {
            Head::Gaussian { dim } => dim,
            Head::Categorical { .. } => 1,
        }
    }

    /// Log-std parameters: one per action dimension, none for a categorical head.
    pub fn logstd_len(&self) -> usize {
        match *self {
            Head::Gaussian { dim } => dim,
            Head::Categorical { .. } => 0,
        }
    }
}

/// `[obs_dim, 64, 64, out]`.
pub fn network_sizes(obs_dim: usize, out: usize) -> Vec<usize> {
    let mut s = vec![obs_dim];
    s.extend_from_slice(&HIDDEN);
    s.push(out);
    s
}

/// The networks and the log-std, with their gradient accumulators.
#[derive(Clone, Debug)]
pub struct Agent {
    head: Head,
    critic: Mlp,
    actor: Mlp,
    logstd: Vec<f32>,
    logstd_grad: Vec<f32>,
}

impl Agent {
    /// CleanRL's init: the critic is built (and drawn) first, then the actor; log-std 0.
    pub fn new<R: Rng + ?Sized>(obs_dim: usize, head: Head, rng: &mut R) -> Self {
        let critic = Mlp::new_orthogonal(&network_sizes(obs_dim, 1), HIDDEN_GAIN, CRITIC_OUTPUT_GAIN, rng);
        let actor = Mlp::new_orthogonal(
            &network_sizes(obs_dim, head.actor_outputs()),
            HIDDEN_GAIN,
            ACTOR_OUTPUT_GAIN,
            rng,
        );
        Agent {
            head,
            critic,
            actor,
            logstd: vec![0.0; head.logstd_len()],
            logstd_grad: vec![0.0; head.logstd_len()],
        }
    }

    /// From stored parameters; errors, naming the group, on a length mismatch.
    pub fn from_params(
        obs_dim: usize,
        head: Head,
        critic: &[f32],
        actor: &[f32],
        logstd: &[f32],
    ) -> Result<Self, Error> {
        let (critic_sizes, actor_sizes) = (network_sizes(obs_dim, 1), network_sizes(obs_dim, head.actor_outputs()));
        for (what, sizes, got) in [
            ("critic", &critic_sizes, critic.len()),
            ("actor", &actor_sizes, actor.len()),
        ] {
            let expected = Mlp::zeros(sizes).num_params();
            if got != expected {
                return Err(Error::Checkpoint(format!(
                    "checkpoint {what}: {got} parameters, a {sizes:?} network has {expected}"
                )));
            }
        }
        if logstd.len() != head.logstd_len() {
            return Err(Error::Checkpoint(format!(
                "checkpoint log-std: {} parameters, the {head:?} head has {}",
                logstd.len(),
                head.logstd_len()
            )));
        }
        Ok(Agent {
            head,
            critic: Mlp::from_params(&critic_sizes, critic),
            actor: Mlp::from_params(&actor_sizes, actor),
            logstd: logstd.to_vec(),
            logstd_grad: vec![0.0; logstd.len()],
        })
    }

    /// The head.
    pub fn head(&self) -> Head {
        self.head
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.critic.in_dim()
    }

    /// The critic `V(obs)`.
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// The actor: the mean network, or the logits.
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// `actor_logstd` (empty for a categorical head).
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

    /// The actor's outputs (mean or logits) for one observation (a batch of one).
    pub fn actor_outputs(&self, obs: &[f32], out: &mut [f32], scratch: &mut MlpScratch) {
        self.actor.forward(obs, out, scratch);
    }

    /// `V(obs)` of one observation.
    pub fn value(&self, obs: &[f32], scratch: &mut MlpScratch) -> f32 {
        let mut value = [0.0f32];
        self.critic.forward(obs, &mut value, scratch);
        value[0]
    }

    /// Zero every gradient accumulator.
    pub fn zero_grad(&mut self) {
        self.critic.zero_grad();
        self.actor.zero_grad();
        self.logstd_grad.fill(0.0);
    }

    /// Training forward passes on a minibatch (kept for [`Agent::backward`]).
    pub(crate) fn forward_train(&mut self, obs: &[f32], actor_out: &mut [f32], value: &mut [f32]) {
        self.actor.forward_train(obs, actor_out);
        self.critic.forward_train(obs, value);
    }

    /// Backward passes of the last [`Agent::forward_train`], plus the log-std gradient.
    pub(crate) fn backward(&mut self, d_actor: &[f32], d_value: &[f32], d_logstd: &[f64]) {
        self.actor.backward(d_actor);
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
            logstd: adam(agent.logstd.len()),
        }
    }

    /// Errors unless the states are sized for `agent` and have taken the same steps.
    pub fn check(&self, agent: &Agent) -> Result<(), Error> {
        let sized = self.critic.num_params() == agent.critic.num_params()
            && self.actor.num_params() == agent.actor.num_params()
            && self.logstd.num_params() == agent.logstd.len();
        let in_step =
            self.critic.step_count() == self.actor.step_count() && self.actor.step_count() == self.logstd.step_count();
        if sized && in_step {
            Ok(())
        } else {
            Err(Error::Checkpoint(
                "checkpoint: optimizer state does not match the networks".into(),
            ))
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
