//! Random initialisers: a deterministic standard-normal sampler on any `rand_core::Rng`,
//! Flax's default `lecun_normal` and torch's `orthogonal_` (as used by CleanRL's
//! `layer_init`).
//!
//! Kernels are filled in this module's storage layout: row-major `n_in × n_out` (Flax's
//! `Dense` kernel layout; torch's `Linear.weight` is its transpose).

use nalgebra::DMatrix;
use rand_core::Rng;

/// Divisor that makes a standard normal truncated to [-2, 2] unit-variance (Flax's constant).
pub const TRUNC_NORMAL_STD: f64 = 0.879_625_661_034_239_8;

/// Uniform on [0, 1) with 53 random bits (one `next_u64`).
#[inline]
pub fn uniform_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// One standard-normal draw by Box–Muller: consumes exactly two `next_u64` and returns the
/// cosine branch (the sine branch is discarded, so the sampler is stateless). Uses `libm`,
/// so the value is bit-identical on every platform for a given RNG state.
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // u1 in (0, 1], so ln(u1) is finite.
    let u1 = ((rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64);
    let u2 = uniform_f64(rng);
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(core::f64::consts::TAU * u2)
}

/// Standard normal truncated to `[lo, hi]` by rejection (same distribution as JAX's
/// inverse-CDF `random.truncated_normal`; the draw sequence of course differs).
pub fn truncated_standard_normal<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    assert!(lo < hi, "empty truncation interval");
    loop {
        let z = standard_normal(rng);
        if (lo..=hi).contains(&z) {
            return z;
        }
    }
}

/// Flax `nn.initializers.lecun_normal()` (= `variance_scaling(1.0, "fan_in",
/// "truncated_normal")`): truncated standard normal on [-2, 2], divided by
/// [`TRUNC_NORMAL_STD`], times `sqrt(1 / fan_in)`. Fills `w` in memory order.
pub fn lecun_normal_fill<R: Rng + ?Sized>(w: &mut [f32], fan_in: usize, rng: &mut R) {
    assert!(fan_in > 0, "fan_in must be positive");
    let std = (1.0 / fan_in as f64).sqrt() / TRUNC_NORMAL_STD;
    for x in w {
        *x = (truncated_standard_normal(rng, -2.0, 2.0) * std) as f32;
    }
}

/// torch `nn.init.orthogonal_(weight, gain)` for a `Linear(n_in, n_out)`, written into `w`
/// in this module's layout (`w[k * n_out + j]` = torch `weight[j][k]`).
///
/// Exactly torch's recipe on the torch-shaped `rows = n_out, cols = n_in` matrix: draw a
/// `rows × cols` Gaussian (row-major draw order), transpose it if `rows < cols`, take the
/// reduced QR, multiply `Q`'s columns by `sign(diag R)`, transpose back if needed and scale by
/// `gain`. QR runs in f64 (nalgebra's Householder) and is cast to f32 at the end. Result:
/// torch `W·Wᵀ = gain²·I` if `n_out ≤ n_in`, `Wᵀ·W = gain²·I` otherwise.
pub fn orthogonal_fill<R: Rng + ?Sized>(w: &mut [f32], n_in: usize, n_out: usize, gain: f64, rng: &mut R) {
    assert_eq!(w.len(), n_in * n_out, "kernel buffer has the wrong size");
    if w.is_empty() {
        return;
    }
    let (rows, cols) = (n_out, n_in);
    // Row-major draw order, like torch's `normal_` on a contiguous tensor.
    let mut g = DMatrix::<f64>::zeros(rows, cols);
    for r in 0..rows {
        for c in 0..cols {
            g[(r, c)] = standard_normal(rng);
        }
    }
    let transposed = rows < cols;
    let m = if transposed { g.transpose() } else { g };
    // m is tall (or square): reduced Q is m.nrows × m.ncols.
    let qr = m.qr();
    let mut q = qr.q();
    let r = qr.r();
    for c in 0..q.ncols() {
        let d = r[(c, c)];
        // torch: d.sign() (0 for an exactly-zero diagonal, which has probability 0).
        let s = if d > 0.0 {
            1.0
        } else if d < 0.0 {
            -1.0
        } else {
            0.0
        };
        q.column_mut(c).scale_mut(s);
    }
    let wt = if transposed { q.transpose() } else { q }; // rows × cols = n_out × n_in
    for k in 0..n_in {
        for j in 0..n_out {
            w[k * n_out + j] = (gain * wt[(j, k)]) as f32;
        }
    }
}

/// Unbiased uniform integer in `[0, bound)` (Lemire's multiply-and-reject on `next_u64`).
pub fn uniform_below<R: Rng + ?Sized>(rng: &mut R, bound: u64) -> u64 {
    assert!(bound > 0, "uniform_below needs a positive bound");
    let mut m = u128::from(rng.next_u64()) * u128::from(bound);
    if (m as u64) < bound {
        let threshold = bound.wrapping_neg() % bound;
        while (m as u64) < threshold {
            m = u128::from(rng.next_u64()) * u128::from(bound);
        }
    }
    (m >> 64) as u64
}

/// In-place Fisher–Yates shuffle: for `i` from `len − 1` down to 1, swap `i` with
/// `j = uniform_below(i + 1)`.
pub fn shuffle<T, R: Rng + ?Sized>(xs: &mut [T], rng: &mut R) {
    for i in (1..xs.len()).rev() {
        let j = uniform_below(rng, i as u64 + 1) as usize;
        xs.swap(i, j);
    }
}
