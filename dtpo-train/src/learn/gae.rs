//! Generalized advantage estimation over a `t`-major batch of `n_envs` interleaved environments.

/// Advantages for a batch laid out as `index = t·n_envs + e`.
///
/// `values[i]` is V(s_i) for the stored observation, `bootstrap[e]` the value after the last step
/// of environment `e` (the reference uses 0). A done (termination or time limit: the reference
/// treats both as terminal) cuts both the bootstrap and the trace:
/// `δ_t = r_t + γ(1 − d_t)V_{t+1} − V_t`, `A_t = δ_t + γλ(1 − d_t)A_{t+1}`.
pub fn advantages(
    rewards: &[f64],
    values: &[f64],
    dones: &[bool],
    bootstrap: &[f64],
    n_envs: usize,
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    advantages_with_truncation(rewards, values, dones, bootstrap, None, n_envs, gamma, lambda)
}

/// [`advantages`], but a done step `i` bootstraps with `done_values[i]` (V of the episode's final
/// observation for a time limit, 0 for a true termination): `δ_t = r_t + γ·V_final − V_t`. The
/// trace is still cut, so the next episode's advantages never leak back.
#[allow(clippy::too_many_arguments)]
pub fn advantages_with_truncation(
    rewards: &[f64],
    values: &[f64],
    dones: &[bool],
    bootstrap: &[f64],
    done_values: Option<&[f64]>,
    n_envs: usize,
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    let n = rewards.len();
    debug_assert!(values.len() == n && dones.len() == n && bootstrap.len() == n_envs && n.is_multiple_of(n_envs));
    debug_assert!(done_values.is_none_or(|d| d.len() == n));
    let mut adv = vec![0.0; n];
    let steps = n / n_envs;
    for (e, last_value) in bootstrap.iter().enumerate() {
        let mut next_adv = 0.0;
        let mut next_value = *last_value;
        for t in (0..steps).rev() {
            let i = t * n_envs + e;
            let not_done = if dones[i] { 0.0 } else { 1.0 };
            let after = match done_values {
                Some(d) if dones[i] => d[i],
                _ => not_done * next_value,
            };
            let delta = rewards[i] + gamma * after - values[i];
            next_adv = delta + gamma * lambda * not_done * next_adv;
            adv[i] = next_adv;
            next_value = values[i];
        }
    }
    adv
}

/// `(x − mean) / (std + 1e-8)` with the population standard deviation, in place.
pub fn normalize(x: &mut [f64]) {
    if x.is_empty() {
        return;
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    let scale = 1.0 / (var.sqrt() + 1e-8);
    for v in x {
        *v = (*v - mean) * scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_trajectory_with_a_done() {
        // one env, 4 steps, done after step 1, bootstrap 0 at the end
        let r = [1.0, 2.0, 3.0, 4.0];
        let v = [0.5, 0.25, 1.0, 2.0];
        let d = [false, true, false, false];
        let (g, l) = (0.9, 0.5);
        let a = advantages(&r, &v, &d, &[0.0], 1, g, l);
        let d3 = 4.0 + 0.0 - 2.0;
        let d2 = 3.0 + g * 2.0 - 1.0;
        let d1 = 2.0 - 0.25; // done: no bootstrap
        let d0 = 1.0 + g * 0.25 - 0.5;
        let a3 = d3;
        let a2 = d2 + g * l * a3;
        let a1 = d1;
        let a0 = d0 + g * l * a1;
        for (x, y) in a.iter().zip([a0, a1, a2, a3]) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
    }

    #[test]
    fn truncation_bootstraps_from_the_final_observation_but_cuts_the_trace() {
        let r = [1.0, 2.0, 3.0, 4.0];
        let v = [0.5, 0.25, 1.0, 2.0];
        let d = [false, true, false, false];
        let (g, l) = (0.9, 0.5);
        let finals = [0.0, 8.0, 0.0, 0.0];
        let a = advantages_with_truncation(&r, &v, &d, &[0.0], Some(&finals), 1, g, l);
        let plain = advantages(&r, &v, &d, &[0.0], 1, g, l);
        let d1 = 2.0 + g * 8.0 - 0.25;
        let d0 = 1.0 + g * 0.25 - 0.5;
        assert_eq!(&a[2..], &plain[2..], "the next episode is untouched");
        assert!((a[1] - d1).abs() < 1e-12, "{a:?}");
        assert!((a[0] - (d0 + g * l * d1)).abs() < 1e-12, "{a:?}");
        // All-zero final values are the reference's terminal treatment.
        assert_eq!(
            advantages_with_truncation(&r, &v, &d, &[0.0], Some(&[0.0; 4]), 1, g, l),
            plain
        );
    }

    #[test]
    fn interleaved_envs_are_independent() {
        // two envs interleaved: each must equal its own single-env computation
        let r = [1.0, -1.0, 2.0, -2.0, 3.0, -3.0];
        let v = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let d = [false, false, true, false, false, true];
        let a = advantages(&r, &v, &d, &[0.7, 0.0], 2, 0.99, 0.95);
        let a0 = advantages(
            &[1.0, 2.0, 3.0],
            &[0.1, 0.3, 0.5],
            &[false, true, false],
            &[0.7],
            1,
            0.99,
            0.95,
        );
        let a1 = advantages(
            &[-1.0, -2.0, -3.0],
            &[0.2, 0.4, 0.6],
            &[false, false, true],
            &[0.0],
            1,
            0.99,
            0.95,
        );
        assert_eq!([a[0], a[2], a[4]], [a0[0], a0[1], a0[2]]);
        assert_eq!([a[1], a[3], a[5]], [a1[0], a1[1], a1[2]]);
    }

    #[test]
    fn normalize_gives_zero_mean_unit_population_std() {
        let mut x = [1.0, 2.0, 3.0, 4.0];
        normalize(&mut x);
        let mean: f64 = x.iter().sum::<f64>() / 4.0;
        let var: f64 = x.iter().map(|v| v * v).sum::<f64>() / 4.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-6);
    }
}
