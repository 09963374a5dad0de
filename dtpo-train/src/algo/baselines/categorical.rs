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
    let u = crate::learn::mlp::init::uniform_f64(rng);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::TrainRng;
    use rand_core::{Rng, SeedableRng};

    fn log_probs(logits: &[f32]) -> Vec<f64> {
        let mut out = vec![0.0; logits.len()];
        log_softmax(logits, &mut out);
        out
    }

    #[test]
    fn log_softmax_is_the_log_of_normalized_exponentials_without_overflow() {
        let logits = [0.3f32, -1.2, 2.0, 0.0];
        let lp = log_probs(&logits);
        let z: f64 = logits.iter().map(|&l| f64::from(l).exp()).sum();
        for (l, p) in logits.iter().zip(&lp) {
            assert!((p - (f64::from(*l).exp() / z).ln()).abs() < 1e-14, "{p}");
        }
        assert!((lp.iter().map(|p| p.exp()).sum::<f64>() - 1.0).abs() < 1e-15);
        // Logits far beyond exp's range: shifting by the largest keeps them finite (and equal,
        // up to the rounding of the shift, to the same differences near 0).
        let big = log_probs(&[1000.0, 999.0, -1000.0]);
        let small = log_probs(&[1.0, 0.0, -1999.0]);
        assert!(
            big.iter().zip(&small).all(|(b, s)| (b - s).abs() < 1e-12),
            "{big:?} {small:?}"
        );
        assert!(big[2].is_finite() && big[2] < -1900.0);
        // Equal logits: the uniform distribution.
        assert!(log_probs(&[5.0; 4]).iter().all(|p| (p + 4f64.ln()).abs() < 1e-15));
    }

    #[test]
    fn entropy_is_ln_n_for_uniform_and_zero_for_certain() {
        assert!((entropy(&log_probs(&[0.0; 3])) - 3f64.ln()).abs() < 1e-15);
        assert_eq!(entropy(&log_probs(&[0.0, -1e30])), 0.0);
        let lp = log_probs(&[0.5, -0.25]);
        let direct = -lp.iter().map(|l| l.exp() * l).sum::<f64>();
        assert_eq!(entropy(&lp), direct);
        assert!(entropy(&lp) > 0.0 && entropy(&lp) < 2f64.ln());
    }

    #[test]
    fn samples_follow_the_probabilities_and_skip_impossible_actions() {
        let lp = log_probs(&[0.0, 1.0, -0.5, f32::MIN]);
        let mut counts = [0usize; 4];
        let mut rng = TrainRng::seed_from_u64(4);
        let n = 200_000;
        for _ in 0..n {
            counts[sample(&lp, &mut rng)] += 1;
        }
        assert_eq!(counts[3], 0, "an action of probability 0 was drawn");
        for i in 0..3 {
            let p = lp[i].exp();
            let freq = counts[i] as f64 / n as f64;
            // Four standard errors.
            assert!(
                (freq - p).abs() < 4.0 * (p * (1.0 - p) / n as f64).sqrt(),
                "action {i}: {freq} vs {p}"
            );
        }
        // One uniform draw per sample, so the stream stays in step with the rollout's other draws.
        let (mut a, mut b) = (TrainRng::seed_from_u64(9), TrainRng::seed_from_u64(9));
        sample(&lp, &mut a);
        crate::learn::mlp::init::uniform_f64(&mut b);
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn argmax_takes_the_first_largest_logit() {
        assert_eq!(argmax(&[0.1, 0.7, -2.0]), 1);
        assert_eq!(argmax(&[0.7, 0.7, 0.7]), 0);
        assert_eq!(argmax(&[-1.0, 3.0, 3.0]), 1);
        assert_eq!(argmax(&[2.0]), 0);
    }

    /// Central differences of `f` in each logit, in f64 (the logits are perturbed through f32,
    /// so the step is one an f32 represents exactly around these values).
    fn finite_differences(logits: &[f32], f: impl Fn(&[f64]) -> f64) -> Vec<f64> {
        let h = 1.0 / 1024.0;
        (0..logits.len())
            .map(|j| {
                let at = |d: f32| {
                    let mut l = logits.to_vec();
                    l[j] += d;
                    f(&log_probs(&l))
                };
                (at(h) - at(-h)) / (2.0 * f64::from(h))
            })
            .collect()
    }

    #[test]
    fn log_prob_and_entropy_gradients_match_finite_differences() {
        for logits in [[0.3f32, -1.25, 2.0], [0.0, 0.0, 0.0], [4.0, -3.0, 0.5]] {
            let lp = log_probs(&logits);
            for action in 0..3 {
                let mut analytic = vec![0.0; 3];
                log_prob_grad(&lp, action, 1.0, &mut analytic);
                let fd = finite_differences(&logits, |lp| lp[action]);
                for (a, f) in analytic.iter().zip(&fd) {
                    assert!((a - f).abs() < 1e-6, "log p[{action}] at {logits:?}: {a} vs {f}");
                }
                // The scale multiplies.
                let mut scaled = vec![0.0; 3];
                log_prob_grad(&lp, action, -0.5, &mut scaled);
                assert!(scaled.iter().zip(&analytic).all(|(s, a)| *s == -0.5 * a));
            }
            let mut analytic = vec![0.25; 3];
            add_entropy_grad(&lp, entropy(&lp), 1.0, &mut analytic);
            let fd = finite_differences(&logits, entropy);
            for (a, f) in analytic.iter().zip(&fd) {
                // add_entropy_grad adds to what is there (0.25).
                assert!(
                    (a - 0.25 - f).abs() < 1e-6,
                    "entropy at {logits:?}: {} vs {f}",
                    a - 0.25
                );
            }
        }
    }
}
