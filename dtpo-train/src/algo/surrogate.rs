//! The PPO surrogate of DTPO and DTPO-c, its gradient with respect to the per-sample tree
//! outputs, the global gradient clip, and the regression targets ([reference notes](../../docs/reference-algorithm.md) §3).
//!
//! The surrogate is **summed** over samples and **maximized**; targets are `Z + η·G` (ascent).

/// `ln(2π)`.
const LOG_2PI: f64 = 1.8378770664093453;

/// Log-density of `a` under `N(mu, exp(log_std)²)`.
pub fn gaussian_logp(a: f64, mu: f64, log_std: f64) -> f64 {
    let z = (a - mu) / log_std.exp();
    -0.5 * (z * z + 2.0 * log_std + LOG_2PI)
}

/// Log-density of the action row `a` under the diagonal Gaussian of one output row
/// `[μ_0…μ_{d−1}, log σ_0…log σ_{d−1}]`: the sum of the per-dimension densities (for d = 1,
/// exactly [`gaussian_logp`]).
pub fn diag_gaussian_logp(a: &[f32], row: &[f64]) -> f64 {
    let d = a.len();
    let mut lp = gaussian_logp(f64::from(a[0]), row[0], row[d]);
    for j in 1..d {
        lp += gaussian_logp(f64::from(a[j]), row[j], row[d + j]);
    }
    lp
}

/// `min(r·A, clip(r, 1 − ε, 1 + ε)·A)` and whether the unclipped branch carries the gradient.
///
/// Inside the clip range both branches are equal and have the same slope (JAX splits the tie
/// ½/½, which sums to the unclipped gradient); outside it, the gradient flows only when the
/// unclipped branch is the strict minimum.
fn clipped_term(r: f64, adv: f64, eps: f64) -> (f64, bool) {
    let clipped = r.clamp(1.0 - eps, 1.0 + eps);
    let (u, c) = (r * adv, clipped * adv);
    let inside = (1.0 - eps..=1.0 + eps).contains(&r);
    (u.min(c), inside || u < c)
}

/// DTPO-c surrogate over rows `z[i] = [μ_i…, log σ_i…]` (one μ and one log σ per action
/// dimension; `d = actions.len() / adv.len()` dimensions) of the stored (clipped) actions. Writes
/// `∂L/∂z` into `grad` when given (same layout).
pub fn continuous_surrogate(
    z: &[f64],
    actions: &[f32],
    prev_logp: &[f64],
    adv: &[f64],
    eps: f64,
    mut grad: Option<&mut [f64]>,
) -> f64 {
    let d = actions.len() / adv.len().max(1);
    let mut total = 0.0;
    for i in 0..adv.len() {
        let row = &z[2 * d * i..2 * d * (i + 1)];
        let a = &actions[d * i..d * (i + 1)];
        let r = (diag_gaussian_logp(a, row) - prev_logp[i]).exp();
        let (term, active) = clipped_term(r, adv[i], eps);
        total += term;
        if let Some(g) = grad.as_deref_mut() {
            let g = &mut g[2 * d * i..2 * d * (i + 1)];
            for j in 0..d {
                let (mu, log_std) = (row[j], row[d + j]);
                let (g_mu, g_ls) = if active {
                    let var = (2.0 * log_std).exp();
                    let diff = f64::from(a[j]) - mu;
                    let s = adv[i] * r;
                    (s * diff / var, s * (diff * diff / var - 1.0))
                } else {
                    (0.0, 0.0)
                };
                g[j] = g_mu;
                g[d + j] = g_ls;
            }
        }
    }
    total
}

/// Softmax of one row into `out`.
pub fn softmax(logits: &[f64], out: &mut [f64]) {
    let m = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut s = 0.0;
    for (o, l) in out.iter_mut().zip(logits) {
        *o = (l - m).exp();
        s += *o;
    }
    for o in out.iter_mut() {
        *o /= s;
    }
}

/// [`softmax`] of the last row asked for, kept while the next rows are bit-for-bit the same.
///
/// A tree gives every sample of a leaf the same logit row, and consecutive samples of a rollout
/// often share a leaf, so most rows repeat the previous one; reusing its softmax saves `k` calls
/// of `exp` and changes no bit of the result.
#[derive(Debug, Default)]
pub struct SoftmaxMemo {
    key: Vec<u64>,
    value: Vec<f64>,
}

impl SoftmaxMemo {
    /// The softmax of `row`.
    pub fn get(&mut self, row: &[f64]) -> &[f64] {
        let same = self.key.len() == row.len() && self.key.iter().zip(row).all(|(k, v)| *k == v.to_bits());
        if !same {
            self.key.clear();
            self.key.extend(row.iter().map(|v| v.to_bits()));
            self.value.resize(row.len(), 0.0);
            softmax(row, &mut self.value);
        }
        &self.value
    }
}

/// Discrete DTPO surrogate over logit rows `z` (`N × k`): `r = π(a)/(π_old(a) + 1e-6)`.
pub fn discrete_surrogate(
    z: &[f64],
    k: usize,
    actions: &[f32],
    prev_proba: &[f64],
    adv: &[f64],
    eps: f64,
    mut grad: Option<&mut [f64]>,
) -> f64 {
    let mut memo = SoftmaxMemo::default();
    let mut total = 0.0;
    for i in 0..actions.len() {
        let a = actions[i] as usize;
        let pi = memo.get(&z[i * k..(i + 1) * k]);
        let r = pi[a] / (prev_proba[i * k + a] + 1e-6);
        let (term, active) = clipped_term(r, adv[i], eps);
        total += term;
        if let Some(g) = grad.as_deref_mut() {
            let row = &mut g[i * k..(i + 1) * k];
            for (j, gj) in row.iter_mut().enumerate() {
                *gj = if active {
                    adv[i] * r * (f64::from(u8::from(j == a)) - pi[j])
                } else {
                    0.0
                };
            }
        }
    }
    total
}

/// Scales `grad` by `min(1, max_norm / (‖grad‖ + 1e-6))` (one norm over the whole matrix).
/// Returns the norm before clipping.
pub fn clip_global_norm(grad: &mut [f64], max_norm: f64) -> f64 {
    let norm = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
    let scale = (max_norm / (norm + 1e-6)).min(1.0);
    if scale < 1.0 {
        for g in grad.iter_mut() {
            *g *= scale;
        }
    }
    norm
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// DTPO-c targets: `nan_to_num(Z + η·G)`, each μ clipped to its dimension's `[low, high]`,
/// each log σ to `[−5, 2]` (rows as in [`continuous_surrogate`], `d = low.len()`).
pub fn continuous_targets(z: &[f64], grad: &[f64], eta: f64, low: &[f64], high: &[f64]) -> Vec<f64> {
    let d = low.len();
    let mut out = Vec::with_capacity(z.len());
    for (zr, gr) in z.chunks_exact(2 * d).zip(grad.chunks_exact(2 * d)) {
        for j in 0..d {
            out.push(finite_or_zero(zr[j] + eta * gr[j]).clamp(low[j], high[j]));
        }
        for j in d..2 * d {
            out.push(finite_or_zero(zr[j] + eta * gr[j]).clamp(-5.0, 2.0));
        }
    }
    out
}

/// DTPO targets: the probability rows `softmax(Z + η·G)`.
pub fn discrete_targets(z: &[f64], grad: &[f64], eta: f64, k: usize) -> Vec<f64> {
    let mut out = vec![0.0; z.len()];
    let mut row = vec![0.0; k];
    for ((o, zr), gr) in out.chunks_exact_mut(k).zip(z.chunks_exact(k)).zip(grad.chunks_exact(k)) {
        for j in 0..k {
            row[j] = zr[j] + eta * gr[j];
        }
        softmax(&row, o);
    }
    out
}

/// A discrete leaf from its samples' mean target probabilities `p`: the reference's logits
/// `ln(p + 1e-6)`, stored as the policy they define, `softmax(ln(p + 1e-6))` (the trainer's
/// logits are the logarithms of these, equal to the reference's up to a constant per leaf,
/// which no softmax sees).
pub fn discrete_leaf(p: &[f64]) -> Vec<f32> {
    let shifted: Vec<f64> = p.iter().map(|v| v.max(0.0) + 1e-6).collect();
    let total: f64 = shifted.iter().sum();
    shifted.iter().map(|v| (v / total) as f32).collect()
}

/// The reference's σ schedule: 1 until 75 % of the run, then linear in σ down to 0.1 at the
/// last iteration.
pub fn sigma_schedule(t: usize, max_iterations: usize) -> f64 {
    sigma_schedule_from(t, max_iterations, crate::config::PAPER_SIGMA_DECAY_START)
}

/// [`sigma_schedule`] with the decay starting at fraction `start` of the run instead of 0.75:
/// σ = 1 while `f ≤ start`, then linear in σ to 0.1 at the last iteration.
pub fn sigma_schedule_from(t: usize, max_iterations: usize, start: f64) -> f64 {
    let f = if max_iterations > 1 {
        t as f64 / (max_iterations - 1) as f64
    } else {
        1.0
    };
    if f <= start || start >= 1.0 {
        1.0
    } else {
        1.0 - 0.9 * (f - start) / (1.0 - start)
    }
}

/// Mean Shannon entropy of the softmax of each row (the reference's early-stop statistic).
pub fn mean_softmax_entropy(z: &[f64], k: usize) -> f64 {
    let mut memo = SoftmaxMemo::default();
    let rows = z.len() / k.max(1);
    let mut total = 0.0;
    for r in z.chunks_exact(k) {
        let p = memo.get(r);
        total -= p.iter().filter(|v| **v > 0.0).map(|v| v * v.ln()).sum::<f64>();
    }
    if rows == 0 { 0.0 } else { total / rows as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central finite differences of the DTPO-c surrogate at `z` against its closed-form
    /// gradient, column by column; returns the gradient.
    fn assert_continuous_gradient_matches_finite_differences(
        z: &[f64],
        actions: &[f32],
        prev: &[f64],
        adv: &[f64],
    ) -> Vec<f64> {
        let mut g = vec![0.0; z.len()];
        continuous_surrogate(z, actions, prev, adv, 0.2, Some(&mut g));
        for j in 0..z.len() {
            let h = 1e-6;
            let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
            zp[j] += h;
            zm[j] -= h;
            let fd = (continuous_surrogate(&zp, actions, prev, adv, 0.2, None)
                - continuous_surrogate(&zm, actions, prev, adv, 0.2, None))
                / (2.0 * h);
            assert!(
                (fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "column {j}: fd {fd} vs {}",
                g[j]
            );
        }
        g
    }

    /// Central finite differences of the surrogate against the closed-form gradient, at points
    /// inside and outside the clip range.
    #[test]
    fn continuous_gradient_matches_finite_differences() {
        let actions = [0.3f32, -1.2, 2.0, 0.0];
        let z = [0.1, -0.2, -1.0, -0.5, 1.5, 0.3, 0.0, 0.0];
        let z_old = [0.0, 0.0, -1.1, -0.4, 1.0, 0.3, 0.05, 0.1];
        let prev: Vec<f64> = (0..4)
            .map(|i| gaussian_logp(f64::from(actions[i]), z_old[2 * i], z_old[2 * i + 1]))
            .collect();
        let adv = [1.0, -0.7, 0.4, -2.0];
        assert_continuous_gradient_matches_finite_differences(&z, &actions, &prev, &adv);
        let mut g = [0.0; 8];
        // at the old outputs r = 1 and the gradient is the plain policy gradient
        continuous_surrogate(&z_old, &actions, &prev, &adv, 0.2, Some(&mut g));
        let d = f64::from(actions[0]) - z_old[0];
        assert!((g[0] - adv[0] * d).abs() < 1e-12 && (g[1] - adv[0] * (d * d - 1.0)).abs() < 1e-12);
    }

    /// The same for a two-dimensional action: rows `[μ0, μ1, log σ0, log σ1]`; the ratio uses
    /// the joint density, so each dimension's gradient carries the other's likelihood.
    #[test]
    fn two_dimensional_gradient_matches_finite_differences() {
        let actions = [0.3f32, -0.4, -1.2, 0.9, 2.0, 0.0];
        let z = [0.1, -0.3, -0.2, 0.1, -1.0, 1.0, -0.5, 0.2, 1.5, 0.2, 0.3, -0.4];
        let z_old = [0.0, -0.2, 0.0, 0.0, -1.1, 0.8, -0.4, 0.1, 1.0, 0.1, 0.3, -0.2];
        let prev: Vec<f64> = (0..3)
            .map(|i| diag_gaussian_logp(&actions[2 * i..2 * i + 2], &z_old[4 * i..4 * i + 4]))
            .collect();
        let adv = [1.0, -0.7, 0.4];
        let g = assert_continuous_gradient_matches_finite_differences(&z, &actions, &prev, &adv);
        // per-dimension bounds in the targets
        let t = continuous_targets(&z, &g, 100.0, &[-1.0, -0.5], &[1.0, 0.5]);
        for row in t.chunks_exact(4) {
            assert!((-1.0..=1.0).contains(&row[0]) && (-0.5..=0.5).contains(&row[1]));
            assert!((-5.0..=2.0).contains(&row[2]) && (-5.0..=2.0).contains(&row[3]));
        }
    }

    #[test]
    fn discrete_gradient_matches_finite_differences() {
        let k = 3;
        let actions = [0.0f32, 2.0, 1.0];
        let z = [0.2, -0.1, 0.0, 0.5, 0.5, -1.0, -0.3, 0.8, 0.1];
        let mut prev = vec![0.0; 9];
        for i in 0..3 {
            softmax(&[0.0, 0.1 * i as f64, -0.1], &mut prev[i * 3..i * 3 + 3]);
        }
        let adv = [0.5, -1.0, 1.5];
        let mut g = vec![0.0; 9];
        discrete_surrogate(&z, k, &actions, &prev, &adv, 0.2, Some(&mut g));
        for j in 0..9 {
            let h = 1e-6;
            let (mut zp, mut zm) = (z, z);
            zp[j] += h;
            zm[j] -= h;
            let fd = (discrete_surrogate(&zp, k, &actions, &prev, &adv, 0.2, None)
                - discrete_surrogate(&zm, k, &actions, &prev, &adv, 0.2, None))
                / (2.0 * h);
            assert!(
                (fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "entry {j}: fd {fd} vs {}",
                g[j]
            );
        }
    }

    #[test]
    fn clipped_branch_has_no_gradient() {
        // r far above 1 + ε with A > 0: the clipped branch is the minimum
        let prev = [gaussian_logp(1.0, -1.0, 0.0)];
        let mut g = [9.0; 2];
        let l = continuous_surrogate(&[1.0, 0.0], &[1.0], &prev, &[1.0], 0.2, Some(&mut g));
        assert_eq!(g, [0.0, 0.0]);
        assert!((l - 1.2).abs() < 1e-12);
    }

    #[test]
    fn global_clip_scales_the_whole_matrix() {
        let mut g = [3.0, 4.0, 0.0, 0.0];
        let norm = clip_global_norm(&mut g, 1.0);
        assert_eq!(norm, 5.0);
        let after = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((after - 1.0).abs() < 1e-6);
        let mut small = [0.3, 0.4];
        clip_global_norm(&mut small, 1.0);
        assert_eq!(small, [0.3, 0.4]);
    }

    #[test]
    fn targets_are_clipped_and_nan_free() {
        let t = continuous_targets(
            &[1.9, 1.9, 0.0, 0.0],
            &[1.0, 1.0, f64::NAN, -10.0],
            1.0,
            &[-2.0],
            &[2.0],
        );
        assert_eq!(t, [2.0, 2.0, 0.0, -5.0]);
        let p = discrete_targets(&[0.0, 0.0], &[1.0, -1.0], 1.0, 2);
        assert!((p[0] + p[1] - 1.0).abs() < 1e-12 && p[0] > p[1]);
    }

    #[test]
    fn sigma_schedule_is_flat_then_linear_to_a_tenth() {
        assert_eq!(sigma_schedule(0, 2000), 1.0);
        assert_eq!(sigma_schedule(1499, 2000), 1.0);
        assert!(sigma_schedule(1500, 2000) < 1.0);
        assert!((sigma_schedule(1999, 2000) - 0.1).abs() < 1e-12);
        assert_eq!(sigma_schedule_from(1499, 2000, 0.75), sigma_schedule(1499, 2000));
        assert_eq!(sigma_schedule_from(0, 100, 0.0), 1.0);
        assert!((sigma_schedule_from(99, 100, 0.0) - 0.1).abs() < 1e-12);
        assert!((sigma_schedule_from(50, 101, 0.0) - 0.55).abs() < 1e-12);
        let mid = sigma_schedule(1749, 2000);
        assert!((mid - (1.0 - 0.9 * ((1749.0 / 1999.0) - 0.75) / 0.25)).abs() < 1e-12);
    }

    #[test]
    fn softmax_memo_gives_softmax_bit_for_bit() {
        let rows = [
            vec![0.5, -1.0, 2.0],
            vec![0.5, -1.0, 2.0],
            vec![0.5, -1.0, 2.5],
            vec![0.0, 0.0, 0.0],
            vec![-0.0, 0.0, 0.0],
            vec![0.5, -1.0, 2.0],
        ];
        let mut memo = SoftmaxMemo::default();
        for row in &rows {
            let mut want = vec![0.0; 3];
            softmax(row, &mut want);
            let got = memo.get(row);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
        // A row of another width is not confused with the cached one.
        assert_eq!(memo.get(&[1.0]), &[1.0]);
    }
}
