//! The diagonal Gaussian of DTPO-c's leaves (paper §3.2–3.3).
//!
//! Sampling draws ε ~ N(0, 1) per dimension by Box–Muller from two `u64`s of a `rand_core` RNG and
//! returns `a = clip(μ + σ·ε, low, high)` in `f32`, the action DTPO-c stores and later scores.
//! The log-probability is the plain Gaussian density of that (clipped) action:
//! `ℓ(a; μ, σ) = −½ Σᵢ [((aᵢ − μᵢ)/σᵢ)² + 2 log σᵢ + log 2π]`, in `f64`.

use crate::env::uniform01;
use rand_core::Rng;

/// `log(2π)`.
pub const LOG_2PI: f64 = 1.8378770664093453;

/// One standard normal draw (Box–Muller, cosine branch; consumes two `u64`).
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // u1 in (0, 1] so that ln(u1) is finite.
    let u1 = 1.0 - uniform01(rng);
    let u2 = uniform01(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
}

/// Writes `clip(mean + std·ε, low, high)` into `out` for each dimension (the shortest of the
/// slices decides how many).
pub fn sample_clipped<R: Rng + ?Sized>(
    mean: &[f32],
    std: &[f32],
    low: &[f32],
    high: &[f32],
    rng: &mut R,
    out: &mut [f32],
) {
    for ((((o, m), s), lo), hi) in out.iter_mut().zip(mean).zip(std).zip(low).zip(high) {
        let a = (f64::from(*m) + f64::from(*s) * standard_normal(rng)) as f32;
        *o = if a < *lo {
            *lo
        } else if a > *hi {
            *hi
        } else {
            a
        };
    }
}

/// `log N(action; mean, diag(exp(log_std))²)`, summed over dimensions.
pub fn log_prob(action: &[f32], mean: &[f32], log_std: &[f32]) -> f64 {
    action
        .iter()
        .zip(mean)
        .zip(log_std)
        .map(|((a, m), ls)| {
            let ls = f64::from(*ls);
            let z = (f64::from(*a) - f64::from(*m)) / libm::exp(ls);
            -0.5 * (z * z + 2.0 * ls + LOG_2PI)
        })
        .sum()
}

/// Differential entropy of the diagonal Gaussian, `Σ (log σᵢ + ½ log 2πe)`.
pub fn entropy(log_std: &[f32]) -> f64 {
    log_std.iter().map(|ls| f64::from(*ls) + 0.5 * (LOG_2PI + 1.0)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn log_prob_matches_the_paper_formula() {
        let lp = log_prob(&[0.5], &[0.0], &[0.0]);
        assert!((lp - (-0.5 * (0.25 + LOG_2PI))).abs() < 1e-15);
        let ls = f64::from((0.5f32).ln());
        let lp2 = log_prob(&[1.0, -1.0], &[0.0, 0.0], &[(0.5f32).ln(), 0.0]);
        let z = 1.0 / ls.exp();
        let expect = -0.5 * (z * z + 2.0 * ls + LOG_2PI) - 0.5 * (1.0 + LOG_2PI);
        assert!((lp2 - expect).abs() < 1e-12);
    }

    #[test]
    fn samples_have_the_right_moments_and_respect_the_clip() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 200_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let z = standard_normal(&mut rng);
            s1 += z;
            s2 += z * z;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.01, "{mean} {var}");
        let mut out = [0.0f32];
        for _ in 0..1000 {
            sample_clipped(&[1.9], &[1.0], &[-2.0], &[2.0], &mut rng, &mut out);
            assert!((-2.0..=2.0).contains(&out[0]));
        }
    }

    #[test]
    fn same_seed_same_samples() {
        let draw = |seed| {
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
            (0..100)
                .map(|_| standard_normal(&mut rng).to_bits())
                .collect::<std::vec::Vec<_>>()
        };
        assert_eq!(draw(9), draw(9));
        assert_ne!(draw(9), draw(10));
    }
}
