//! The categorical action distribution of CleanRL's `ppo.py` (`Categorical(logits=actor(s))`):
//! log-probabilities by log-softmax, entropy, sampling and the argmax action, and the gradients
//! the loss needs, all in f64 from the network's f32 logits (torch works in f32; the
//! log-probabilities and the ratio are f64 here as they are for the Gaussian head).

use rand_core::Rng;

/// `log softmax(logits)` into `out`: `lᵢ − m − ln Σⱼ exp(lⱼ − m)` with `m` the largest logit, so
/// that no exponential overflows.
pub fn log_softmax(logits: &[f32], out: &mut [f64]) {
    debug_assert_eq!(logits.len(), out.len());
    let m = logits.iter().fold(f64::NEG_INFINITY, |m, &l| m.max(f64::from(l)));
    let sum: f64 = logits.iter().map(|&l| (f64::from(l) - m).exp()).sum();
    let log_z = m + sum.ln();
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = f64::from(l) - log_z;
    }
}

/// `−Σ pᵢ log pᵢ` from the log-probabilities (an action whose probability underflows to 0
/// contributes 0, as torch's clamped `logits · probs` does).
pub fn entropy(logp: &[f64]) -> f64 {
    -logp.iter().map(|&lp| lp.exp() * lp).sum::<f64>()
}

/// An action drawn from the distribution by inversion of its CDF with one uniform `[0, 1)` draw
/// (torch draws with `multinomial`; the random streams differ anyway). Rounding that leaves the
/// cumulative sum short of 1 falls to the last action with positive probability.
pub fn sample<R: Rng + ?Sized>(logp: &[f64], rng: &mut R) -> usize {
    let u = crate::mlp::init::uniform_f64(rng);
    let mut cum = 0.0;
    let mut last_possible = 0;
    for (i, &lp) in logp.iter().enumerate() {
        let p = lp.exp();
        if p > 0.0 {
            last_possible = i;
        }
        cum += p;
        if u < cum {
            return i;
        }
    }
    last_possible
}

/// The most probable action: the first largest logit (`torch.argmax`), the deterministic policy
/// of the evaluation.
pub fn argmax(logits: &[f32]) -> usize {
    let mut best = 0;
    for (i, &l) in logits.iter().enumerate() {
        if l > logits[best] {
            best = i;
        }
    }
    best
}

/// `∂ log pₐ / ∂lⱼ = [j = a] − pⱼ`, scaled by `scale`, into `out`.
pub fn log_prob_grad(logp: &[f64], action: usize, scale: f64, out: &mut [f64]) {
    for (j, (o, &lp)) in out.iter_mut().zip(logp).enumerate() {
        let indicator = if j == action { 1.0 } else { 0.0 };
        *o = scale * (indicator - lp.exp());
    }
}

/// `∂H/∂lⱼ = −pⱼ (log pⱼ + H)`, scaled by `scale`, added to `out`.
pub fn add_entropy_grad(logp: &[f64], entropy: f64, scale: f64, out: &mut [f64]) {
    for (o, &lp) in out.iter_mut().zip(logp) {
        *o -= scale * lp.exp() * (lp + entropy);
    }
}
