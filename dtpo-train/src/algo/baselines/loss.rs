//! The PPO/RPO minibatch loss and its analytic gradient.
//!
//! `loss = pg_loss − ent_coef·entropy + vf_coef·v_loss` with
//! * `pg_loss = mean(max(−A·r, −A·clip(r, 1 ± clip_coef)))`, `r = exp(logp_new − logp_old)`,
//! * `v_loss = ½·mean(max((V − R)², (V_old + clip(V − V_old, ±clip_coef) − R)²))`,
//! * the policy's log-probability of the stored action: for the Gaussian head, of the
//!   (unclipped) action under `N(μ + z, exp(logstd))`, `z` the RPO noise; for the categorical
//!   head, of the action index under `softmax(logits)`.
//!
//! Gradients flow to the critic through the value loss, and to the actor:
//! * Gaussian: to the mean through `∂logp/∂μ = (a − μ')/σ²`, to the log-std through
//!   `∂logp/∂logσ = ((a − μ')/σ)² − 1` and the entropy's `∂/∂logσ = 1`;
//! * categorical: to the logits through `∂logp_a/∂lⱼ = [j = a] − pⱼ` and the entropy's
//!   `∂H/∂lⱼ = −pⱼ(log pⱼ + H)` (the entropy depends on the state here, so it is a per-sample
//!   mean, not a constant).

use crate::learn::mlp::clipped_value_loss;
use dtpo_core::gaussian::LOG_2PI;
use rand_core::Rng;

use super::agent::{Agent, Head};
use super::categorical;

/// `log N(a; μ, exp(logσ)²)` of one dimension, in f64 (torch's `Normal.log_prob`).
pub fn log_density(a: f64, mean: f64, logstd: f64) -> f64 {
    let z = (a - mean) / logstd.exp();
    -0.5 * z * z - logstd - 0.5 * LOG_2PI
}

/// `(∂/∂μ, ∂/∂logσ)` of [`log_density`].
pub fn log_density_grad(a: f64, mean: f64, logstd: f64) -> (f64, f64) {
    let inv_std = (-logstd).exp();
    let z = (a - mean) * inv_std;
    (z * inv_std, z * z - 1.0)
}

/// `log N(a; μ, diag σ²)` summed over dimensions (`probs.log_prob(action).sum(1)`).
pub fn log_prob(action: &[f32], mean: &[f32], logstd: &[f32]) -> f64 {
    action
        .iter()
        .zip(mean)
        .zip(logstd)
        .map(|((a, m), s)| log_density(f64::from(*a), f64::from(*m), f64::from(*s)))
        .sum()
}

/// Entropy of the diagonal Gaussian, summed over dimensions (the RPO noise shifts the mean
/// only, so it does not change it).
pub fn entropy(logstd: &[f32]) -> f64 {
    dtpo_core::gaussian::entropy(logstd)
}

/// Fills `out` with RPO's `z ~ U(−α, α)` (row-major, one per sample and action dimension), or
/// zeros without drawing anything when `alpha` is `None` (PPO).
pub fn draw_noise<R: Rng + ?Sized>(alpha: Option<f32>, rng: &mut R, out: &mut [f32]) {
    match alpha {
        None => out.fill(0.0),
        Some(alpha) => {
            for z in out {
                // torch `uniform_(a, b)`: a + (b − a)·u.
                let u = crate::learn::mlp::init::uniform_f64(rng) as f32;
                *z = -alpha + (2.0 * alpha) * u;
            }
        }
    }
}

/// The coefficients of the loss.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossCoefs {
    /// Ratio clip (and value clip).
    pub clip_coef: f64,
    /// Clip the value loss.
    pub clip_vloss: bool,
    /// Entropy coefficient.
    pub ent_coef: f64,
    /// Value coefficient.
    pub vf_coef: f64,
    /// Normalize the minibatch advantages.
    pub norm_adv: bool,
}

/// One minibatch, gathered from the rollout.
#[derive(Clone, Debug, Default)]
pub struct Minibatch {
    /// What the policy saw (normalized on a box plant), `b × obs_dim`.
    pub obs: Vec<f32>,
    /// Stored actions, `b × Head::action_width`: unclipped values, or the index as `f32`.
    pub actions: Vec<f32>,
    /// Rollout log-probabilities.
    pub old_logp: Vec<f64>,
    /// GAE advantages (not yet normalized).
    pub advantages: Vec<f32>,
    /// Value targets `A + V_old`.
    pub returns: Vec<f32>,
    /// Rollout values `V_old`.
    pub values: Vec<f32>,
    /// RPO noise on the mean, `b × dim` (zeros for PPO; unused by a categorical head).
    pub noise: Vec<f32>,
}

impl Minibatch {
    /// Samples.
    pub fn len(&self) -> usize {
        self.old_logp.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.old_logp.is_empty()
    }

    /// Empties every buffer (keeps the capacity).
    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.old_logp.clear();
        self.advantages.clear();
        self.returns.clear();
        self.values.clear();
        self.noise.clear();
    }
}

/// What CleanRL logs about one minibatch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MinibatchStats {
    /// The total loss.
    pub loss: f64,
    /// Clipped surrogate loss.
    pub pg_loss: f64,
    /// Value loss (normalized-reward units).
    pub v_loss: f64,
    /// Mean entropy.
    pub entropy: f64,
    /// `mean(−log r)`.
    pub old_approx_kl: f64,
    /// `mean((r − 1) − log r)`.
    pub approx_kl: f64,
    /// Fraction of samples with `|r − 1| > clip_coef`.
    pub clipfrac: f64,
}

/// Scratch buffers of [`loss_and_grad`], grown on first use.
#[derive(Clone, Debug, Default)]
pub struct LossScratch {
    actor_out: Vec<f32>,
    value: Vec<f32>,
    d_actor: Vec<f32>,
    d_value: Vec<f32>,
    adv: Vec<f64>,
    logp: Vec<f64>,
    d_logits: Vec<f64>,
}

/// What the policy-gradient part of the loss sums over a minibatch.
#[derive(Clone, Copy, Debug, Default)]
struct PolicySums {
    pg_loss: f64,
    old_kl: f64,
    kl: f64,
    clipped: usize,
}

impl PolicySums {
    /// Adds one sample's clipped-surrogate term for `logratio` and advantage `a`; returns
    /// `∂loss/∂logp` of the sample (the `1/b` of the mean included).
    fn add(&mut self, logratio: f64, a: f64, clip: f64, inv_b: f64) -> f64 {
        let ratio = logratio.exp();
        self.old_kl += -logratio;
        self.kl += (ratio - 1.0) - logratio;
        if (ratio - 1.0).abs() > clip {
            self.clipped += 1;
        }
        let unclipped = -a * ratio;
        let clipped_term = -a * ratio.clamp(1.0 - clip, 1.0 + clip);
        // torch.max: the unclipped branch wins ties; when the clipped branch is strictly
        // larger the ratio is outside the clip range, where clamp passes no gradient.
        let (term, d_ratio) = if unclipped >= clipped_term {
            (unclipped, -a)
        } else {
            (clipped_term, 0.0)
        };
        self.pg_loss += term;
        d_ratio * ratio * inv_b
    }
}

/// Zeroes the agent's gradients, runs the minibatch forward, and accumulates the gradient of
/// the loss into the agent (no clipping, no step). Returns the minibatch statistics.
pub fn loss_and_grad(agent: &mut Agent, mb: &Minibatch, coefs: &LossCoefs, s: &mut LossScratch) -> MinibatchStats {
    let b = mb.len();
    let head = agent.head();
    let (outs, width) = (head.actor_outputs(), head.action_width());
    debug_assert!(mb.obs.len() == b * agent.obs_dim() && mb.actions.len() == b * width);
    s.actor_out.resize(b * outs, 0.0);
    s.value.resize(b, 0.0);
    s.d_actor.resize(b * outs, 0.0);
    s.d_value.resize(b, 0.0);
    agent.zero_grad();
    agent.forward_train(&mb.obs, &mut s.actor_out, &mut s.value);
    let inv_b = 1.0 / b as f64;

    normalized_advantages(&mb.advantages, coefs.norm_adv, &mut s.adv);

    let (sums, entropy, d_logstd) = match head {
        Head::Gaussian { dim } => gaussian_policy_grad(agent.logstd(), dim, mb, coefs, inv_b, s),
        Head::Categorical { n } => {
            let (sums, entropy) = categorical_policy_grad(n, mb, coefs, inv_b, s);
            (sums, entropy, Vec::new())
        }
    };

    let vclip = coefs.clip_vloss.then_some(coefs.clip_coef as f32);
    let v_loss = clipped_value_loss(&s.value, &mb.returns, &mb.values, vclip, &mut s.d_value);
    let vf = coefs.vf_coef as f32;
    for d in &mut s.d_value {
        *d *= vf;
    }
    agent.backward(&s.d_actor, &s.d_value, &d_logstd);

    let pg_loss = sums.pg_loss * inv_b;
    MinibatchStats {
        loss: pg_loss - coefs.ent_coef * entropy + coefs.vf_coef * v_loss,
        pg_loss,
        v_loss,
        entropy,
        old_approx_kl: sums.old_kl * inv_b,
        approx_kl: sums.kl * inv_b,
        clipfrac: sums.clipped as f64 * inv_b,
    }
}

/// The Gaussian head's surrogate over the minibatch: writes `∂loss/∂μ` into `s.d_actor` and
/// returns the sums, the (state-independent) entropy and `∂loss/∂logσ`.
fn gaussian_policy_grad(
    logstd: &[f32],
    dim: usize,
    mb: &Minibatch,
    coefs: &LossCoefs,
    inv_b: f64,
    s: &mut LossScratch,
) -> (PolicySums, f64, Vec<f64>) {
    debug_assert!(mb.noise.len() == mb.len() * dim && logstd.len() == dim);
    let mut sums = PolicySums::default();
    let mut d_logstd = vec![0.0f64; dim];
    let mut perturbed = vec![0.0f32; dim];
    for i in 0..mb.len() {
        let row = i * dim..(i + 1) * dim;
        // RPO: the perturbed mean, in f32 like `action_mean + z`.
        for (k, p) in perturbed.iter_mut().enumerate() {
            *p = s.actor_out[row.start + k] + mb.noise[row.start + k];
        }
        let logp = log_prob(&mb.actions[row.clone()], &perturbed, logstd);
        let d_logp = sums.add(logp - mb.old_logp[i], s.adv[i], coefs.clip_coef, inv_b);
        for (k, &p) in perturbed.iter().enumerate() {
            let (dm, ds) = log_density_grad(f64::from(mb.actions[row.start + k]), f64::from(p), f64::from(logstd[k]));
            s.d_actor[row.start + k] = (d_logp * dm) as f32;
            d_logstd[k] += d_logp * ds;
        }
    }
    // −ent_coef·mean(Σ_d (logσ_d + c)): ∂/∂logσ_d = −ent_coef.
    for d in &mut d_logstd {
        *d -= coefs.ent_coef;
    }
    (sums, entropy(logstd), d_logstd)
}
/// The categorical head's surrogate and entropy bonus over the minibatch: writes `∂loss/∂l`
/// into `s.d_actor` and returns the sums and the mean entropy.
fn categorical_policy_grad(
    n: usize,
    mb: &Minibatch,
    coefs: &LossCoefs,
    inv_b: f64,
    s: &mut LossScratch,
) -> (PolicySums, f64) {
    s.logp.resize(n, 0.0);
    s.d_logits.resize(n, 0.0);
    let mut sums = PolicySums::default();
    let mut entropy_sum = 0.0;
    for i in 0..mb.len() {
        let row = i * n..(i + 1) * n;
        categorical::log_softmax(&s.actor_out[row.clone()], &mut s.logp);
        // The stored index is exact in f32 (the rollout wrote `i as f32`, with i < n).
        let action = mb.actions[i] as usize;
        let d_logp = sums.add(s.logp[action] - mb.old_logp[i], s.adv[i], coefs.clip_coef, inv_b);
        let h = categorical::entropy(&s.logp);
        entropy_sum += h;
        categorical::log_prob_grad(&s.logp, action, d_logp, &mut s.d_logits);
        // −ent_coef·mean(H): each sample's share of the bonus.
        categorical::add_entropy_grad(&s.logp, h, -coefs.ent_coef * inv_b, &mut s.d_logits);
        for (d, &g) in s.d_actor[row].iter_mut().zip(&s.d_logits) {
            *d = g as f32;
        }
    }
    (sums, entropy_sum * inv_b)
}

/// `(A − mean)/(std + 1e-8)` with the unbiased std when `normalize`, else `A`, into `out`.
pub fn normalized_advantages(adv: &[f32], normalize: bool, out: &mut Vec<f64>) {
    out.clear();
    out.extend(adv.iter().map(|&a| f64::from(a)));
    if !normalize || out.is_empty() {
        return;
    }
    let n = out.len() as f64;
    let mean = out.iter().sum::<f64>() / n;
    let var = out.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / (n - 1.0);
    let scale = 1.0 / (var.sqrt() + 1e-8);
    for a in out {
        *a = (*a - mean) * scale;
    }
}
