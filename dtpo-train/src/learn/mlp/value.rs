//! DTPO's value network (critic) with the PPO-style clipped value loss.

use rand_core::Rng;

use super::Mlp;
use super::adam::{Adam, AdamVariant, OPTAX_EPS};
use super::init::shuffle;

/// DTPO reference critic learning rate (optax.adam, no gradient clipping).
pub const DTPO_VALUE_LR: f64 = 2.5e-4;
/// DTPO reference value-clipping ε.
pub const DTPO_VALUE_CLIP: f32 = 0.2;
/// DTPO reference critic epochs per iteration.
pub const DTPO_VALUE_EPOCHS: usize = 4;
/// DTPO reference critic minibatch size.
pub const DTPO_VALUE_MINIBATCH: usize = 64;

/// Critic architecture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ValueArch {
    /// `obs → Dense(h₀) → tanh → … → Dense(1)`; DTPO's reference is `hidden = [64, 64]`.
    Mlp {
        /// Hidden widths (non-empty; an empty list is the same as [`ValueArch::Linear`]).
        hidden: Vec<usize>,
    },
    /// One `Dense(1)` on the raw observation.
    Linear,
}

impl ValueArch {
    /// DTPO's reference critic: two hidden layers of 64, tanh.
    pub fn dtpo() -> Self {
        Self::Mlp { hidden: vec![64, 64] }
    }

    /// `[obs_dim, hidden…, 1]`.
    pub fn sizes(&self, obs_dim: usize) -> Vec<usize> {
        let mut s = vec![obs_dim];
        if let Self::Mlp { hidden } = self {
            s.extend_from_slice(hidden);
        }
        s.push(1);
        s
    }
}

/// A state-value function `V(obs)` (an [`Mlp`] with one output) plus its optimizer and the
/// minibatch buffers of [`ValueFunction::update_clipped`].
#[derive(Debug, Clone)]
pub struct ValueFunction {
    net: Mlp,
    adam: Adam,
    perm: Vec<usize>,
    mb_obs: Vec<f32>,
    mb_ret: Vec<f32>,
    mb_old: Vec<f32>,
    mb_pred: Vec<f32>,
    mb_grad: Vec<f32>,
}

impl ValueFunction {
    /// Flax-default init (`lecun_normal` kernels, zero biases) and the reference optimizer:
    /// optax.adam, lr [`DTPO_VALUE_LR`], eps 1e-8.
    pub fn new<R: Rng + ?Sized>(obs_dim: usize, arch: &ValueArch, rng: &mut R) -> Self {
        let net = Mlp::new_lecun_normal(&arch.sizes(obs_dim), rng);
        let adam = Adam::new(net.num_params(), DTPO_VALUE_LR, OPTAX_EPS, AdamVariant::Optax);
        Self::from_parts(net, adam)
    }

    /// Any single-output network and optimizer (sizes must match).
    pub fn from_parts(net: Mlp, adam: Adam) -> Self {
        assert_eq!(net.out_dim(), 1, "a value function has one output");
        assert_eq!(adam.num_params(), net.num_params(), "Adam sized for another net");
        Self {
            net,
            adam,
            perm: Vec::new(),
            mb_obs: Vec::new(),
            mb_ret: Vec::new(),
            mb_old: Vec::new(),
            mb_pred: Vec::new(),
            mb_grad: Vec::new(),
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.net.in_dim()
    }

    /// The network.
    pub fn net(&self) -> &Mlp {
        &self.net
    }

    /// The network, mutable.
    pub fn net_mut(&mut self) -> &mut Mlp {
        &mut self.net
    }

    /// The optimizer.
    pub fn adam(&self) -> &Adam {
        &self.adam
    }

    /// The optimizer, mutable (e.g. [`Adam::set_lr`]).
    pub fn adam_mut(&mut self) -> &mut Adam {
        &mut self.adam
    }

    /// `out[i] = V(obs[i])`; `obs` row-major `n × obs_dim`, `out` length `n`.
    pub fn predict(&self, obs: &[f32], out: &mut [f32]) {
        self.net.predict(obs, out);
    }

    /// DTPO's critic update. For each of `epochs` epochs: shuffle an index permutation,
    /// walk it in minibatches of `minibatch` (the last one is the remainder, e.g. 10 000 →
    /// 156 × 64 + 16), and per minibatch take one Adam step on
    ///
    /// `L = 0.5 · mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))`
    ///
    /// (`clip = None`: `L = 0.5 · mean((V − R)²)`, `v_old` unread and may be empty). Returns
    /// the mean of the per-minibatch losses (each minibatch weighted equally), or NaN if no
    /// step was taken.
    ///
    /// * Shuffle: the permutation starts as the identity on every call and is shuffled in
    ///   place each epoch (Fisher–Yates, [`shuffle`]), so each epoch
    ///   permutes the previous epoch's order, like the reference.
    /// * Loss and gradient per minibatch: [`clipped_value_loss`] (ties of the max go to the
    ///   unclipped branch; they occur exactly when `|V − V_old| ≤ ε`, where both branches
    ///   have the same gradient).
    /// * No gradient clipping; one `zero_grad` + `backward` + Adam step per minibatch.
    #[allow(clippy::too_many_arguments)]
    pub fn update_clipped<R: Rng + ?Sized>(
        &mut self,
        obs: &[f32],
        returns: &[f32],
        v_old: &[f32],
        clip: Option<f32>,
        epochs: usize,
        minibatch: usize,
        rng: &mut R,
    ) -> f32 {
        self.update_clipped_by(obs, returns, v_old, clip, epochs, minibatch, |perm| shuffle(perm, rng))
    }

    /// [`ValueFunction::update_clipped`] with the sample order of every epoch given: one epoch
    /// per entry of `orders`, each a permutation of `0..n`. This replays an update whose
    /// minibatches were recorded elsewhere (the tests replay one recorded from the reference).
    ///
    /// Panics if an order is not a permutation of `0..n`.
    pub fn update_clipped_in_orders(
        &mut self,
        obs: &[f32],
        returns: &[f32],
        v_old: &[f32],
        clip: Option<f32>,
        orders: &[Vec<usize>],
        minibatch: usize,
    ) -> f32 {
        let n = returns.len();
        for order in orders {
            let mut seen = vec![false; n];
            assert!(
                order.len() == n && order.iter().all(|&i| i < n && !std::mem::replace(&mut seen[i], true)),
                "an epoch order must be a permutation of 0..{n}"
            );
        }
        let mut epoch = orders.iter();
        self.update_clipped_by(obs, returns, v_old, clip, orders.len(), minibatch, |perm| {
            if let Some(order) = epoch.next() {
                perm.copy_from_slice(order);
            }
        })
    }

    /// The update loop; `next_order` turns the previous epoch's order into this epoch's.
    #[allow(clippy::too_many_arguments)]
    fn update_clipped_by(
        &mut self,
        obs: &[f32],
        returns: &[f32],
        v_old: &[f32],
        clip: Option<f32>,
        epochs: usize,
        minibatch: usize,
        mut next_order: impl FnMut(&mut Vec<usize>),
    ) -> f32 {
        let d = self.net.in_dim();
        let n = returns.len();
        assert!(minibatch > 0, "minibatch must be positive");
        assert_eq!(obs.len(), n * d, "obs must be n × obs_dim");
        if clip.is_some() {
            assert_eq!(v_old.len(), n, "v_old must have one entry per sample");
        }
        let Self {
            net,
            adam,
            perm,
            mb_obs,
            mb_ret,
            mb_old,
            mb_pred,
            mb_grad,
        } = self;
        let cap = minibatch.min(n);
        mb_obs.resize(cap * d, 0.0);
        mb_ret.resize(cap, 0.0);
        mb_old.resize(cap, 0.0);
        mb_pred.resize(cap, 0.0);
        mb_grad.resize(cap, 0.0);
        perm.clear();
        perm.extend(0..n);

        let mut loss_sum = 0.0f64;
        let mut steps = 0usize;
        for _ in 0..epochs {
            next_order(perm);
            for idx in perm.chunks(minibatch) {
                let b = idx.len();
                for (k, &i) in idx.iter().enumerate() {
                    mb_obs[k * d..(k + 1) * d].copy_from_slice(&obs[i * d..(i + 1) * d]);
                    mb_ret[k] = returns[i];
                    if clip.is_some() {
                        mb_old[k] = v_old[i];
                    }
                }
                let pred = &mut mb_pred[..b];
                net.forward_train(&mb_obs[..b * d], pred);
                let old: &[f32] = if clip.is_some() { &mb_old[..b] } else { &[] };
                let loss = clipped_value_loss(pred, &mb_ret[..b], old, clip, &mut mb_grad[..b]);
                loss_sum += loss;
                steps += 1;
                net.zero_grad();
                net.backward(&mb_grad[..b]);
                let (p, g) = net.params_and_grads_mut();
                adam.step(p, g);
            }
        }
        if steps == 0 {
            f32::NAN
        } else {
            (loss_sum / steps as f64) as f32
        }
    }
}

/// The clipped value loss of one minibatch and its gradient:
/// returns `L = 0.5 · mean(max((V − R)², (V_old + clip(V − V_old, −ε, ε) − R)²))` (in f64)
/// and writes `d_pred[i] = ∂L/∂V[i]` (f32). `clip = None` gives `0.5 · mean((V − R)²)` and
/// ignores `v_old` (may be empty). Same formula as CleanRL's `clip_vloss`.
///
/// Gradient of the max: the unclipped branch when `(V−R)² ≥ (V_c−R)²` (ties go to it),
/// else the clipped branch, whose gradient is `V_c − R` when `−ε ≤ V − V_old ≤ ε`
/// (torch's `clamp` convention at the bounds) and 0 outside.
pub fn clipped_value_loss(pred: &[f32], returns: &[f32], v_old: &[f32], clip: Option<f32>, d_pred: &mut [f32]) -> f64 {
    let b = pred.len();
    assert_eq!(returns.len(), b, "returns length != pred length");
    assert_eq!(d_pred.len(), b, "d_pred length != pred length");
    if clip.is_some() {
        assert_eq!(v_old.len(), b, "v_old length != pred length");
    }
    if b == 0 {
        return 0.0;
    }
    let inv_b = 1.0 / b as f32;
    let mut sum = 0.0f64;
    for k in 0..b {
        let (v, r) = (pred[k], returns[k]);
        let e = v - r;
        let (term, g) = match clip {
            None => (e * e, e),
            Some(eps) => {
                let old = v_old[k];
                let dv = v - old;
                let vc = old + dv.clamp(-eps, eps);
                let ec = vc - r;
                let (a, c) = (e * e, ec * ec);
                if a >= c {
                    (a, e)
                } else if (-eps..=eps).contains(&dv) {
                    (c, ec)
                } else {
                    (c, 0.0)
                }
            }
        };
        sum += f64::from(term);
        d_pred[k] = g * inv_b; // d/dV of 0.5 · mean(·)
    }
    0.5 * sum / b as f64
}

/// `1 − Var[target − pred] / Var[target]` (population variances, in f64); NaN when
/// `Var[target] = 0` or the slices are empty (as CleanRL reports it).
pub fn explained_variance(pred: &[f32], target: &[f32]) -> f64 {
    assert_eq!(pred.len(), target.len(), "pred and target lengths differ");
    let n = target.len();
    if n == 0 {
        return f64::NAN;
    }
    let var = |f: &dyn Fn(usize) -> f64| {
        let mean = (0..n).map(f).sum::<f64>() / n as f64;
        (0..n).map(|i| (f(i) - mean).powi(2)).sum::<f64>() / n as f64
    };
    let var_y = var(&|i| f64::from(target[i]));
    if var_y == 0.0 {
        return f64::NAN;
    }
    let var_r = var(&|i| f64::from(target[i]) - f64::from(pred[i]));
    1.0 - var_r / var_y
}
