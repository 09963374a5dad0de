//! Unit and property tests for the mlp module (benchmarks are `#[ignore]`d `bench_*`).

use proptest::prelude::*;
use rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::init::{TRUNC_NORMAL_STD, lecun_normal_fill, orthogonal_fill, shuffle, uniform_f64};
use super::kernels::{self, tanh_f32};
use super::value::{DTPO_VALUE_CLIP, DTPO_VALUE_EPOCHS, DTPO_VALUE_MINIBATCH};
use super::*;

fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

fn uniform_vec<R: Rng>(r: &mut R, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| lo + (hi - lo) * uniform_f64(r) as f32).collect()
}

// ---------------------------------------------------------------- tanh

#[test]
fn tanh_approximation_is_accurate_and_bounded() {
    let mut max_err = 0.0f64;
    let mut x = -12.0f32;
    while x <= 12.0 {
        let y = tanh_f32(x);
        assert!(y.abs() <= 1.0, "tanh({x}) = {y} out of [-1, 1]");
        max_err = max_err.max((f64::from(y) - f64::from(x).tanh()).abs());
        x += 1.0e-3;
    }
    assert!(max_err < 1e-6, "max abs error {max_err}");
    assert_eq!(tanh_f32(0.0), 0.0);
    assert_eq!(tanh_f32(1e-5), 1e-5);
    assert!((tanh_f32(100.0) - 1.0).abs() < 1e-6);
    assert!((tanh_f32(-100.0) + 1.0).abs() < 1e-6);
}

// ---------------------------------------------------------------- f64 reference net

/// Naive f64 forward/backward with the exact tanh (layouts as in `Mlp`).
fn reference_grads(sizes: &[usize], params: &[f32], x: &[f32], d_out: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let p: Vec<f64> = params.iter().map(|&v| f64::from(v)).collect();
    let n = x.len() / sizes[0];
    let mut acts: Vec<Vec<f64>> = vec![x.iter().map(|&v| f64::from(v)).collect()];
    let mut offs = Vec::new();
    let mut off = 0;
    for (li, w) in sizes.windows(2).enumerate() {
        let (ni, no) = (w[0], w[1]);
        offs.push(off);
        let a = &acts[li];
        let mut z = vec![0.0; n * no];
        for i in 0..n {
            for j in 0..no {
                let mut s = p[off + ni * no + j];
                for k in 0..ni {
                    s += a[i * ni + k] * p[off + k * no + j];
                }
                z[i * no + j] = if li + 2 < sizes.len() { s.tanh() } else { s };
            }
        }
        off += ni * no + no;
        acts.push(z);
    }
    let out = acts.last().unwrap().clone();
    let mut g = vec![0.0; p.len()];
    let mut delta = d_out.to_vec();
    for li in (0..sizes.len() - 1).rev() {
        let (ni, no) = (sizes[li], sizes[li + 1]);
        let off = offs[li];
        if li + 2 < sizes.len() {
            for (d, h) in delta.iter_mut().zip(&acts[li + 1]) {
                *d *= 1.0 - h * h;
            }
        }
        let a = &acts[li];
        let mut da = vec![0.0; n * ni];
        for i in 0..n {
            for j in 0..no {
                let dz = delta[i * no + j];
                g[off + ni * no + j] += dz;
                for k in 0..ni {
                    g[off + k * no + j] += a[i * ni + k] * dz;
                    da[i * ni + k] += dz * p[off + k * no + j];
                }
            }
        }
        delta = da;
    }
    (out, g)
}

fn check_against_reference(sizes: &[usize], n: usize, seed: u64) {
    let mut r = rng(seed);
    let mut net = Mlp::new_lecun_normal(sizes, &mut r);
    // Non-zero biases so they are exercised.
    for l in 0..net.num_layers() {
        let b = uniform_vec(&mut r, net.bias(l).len(), -0.3, 0.3);
        net.bias_mut(l).copy_from_slice(&b);
    }
    let x = uniform_vec(&mut r, n * sizes[0], -1.5, 1.5);
    let c = uniform_vec(&mut r, n * net.out_dim(), -1.0, 1.0);
    let mut out = vec![0.0; n * net.out_dim()];
    net.forward_train(&x, &mut out);
    net.zero_grad();
    net.backward(&c);
    let c64: Vec<f64> = c.iter().map(|&v| f64::from(v)).collect();
    let (ref_out, ref_g) = reference_grads(sizes, net.params(), &x, &c64);
    for (a, b) in out.iter().zip(&ref_out) {
        assert!((f64::from(*a) - b).abs() < 1e-4 * (1.0 + b.abs()), "forward {a} vs {b}");
    }
    let scale = ref_g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (a, b)) in net.grads().iter().zip(&ref_g).enumerate() {
        let err = (f64::from(*a) - b).abs();
        assert!(
            err <= 1e-4 * scale + 1e-3 * b.abs(),
            "grad[{i}] {a} vs {b} (scale {scale})"
        );
    }
}

#[test]
fn backward_matches_f64_reference() {
    // Small (nalgebra gemv fallback), mixed, and the real shape (matrixmultiply path).
    check_against_reference(&[3, 4, 2], 3, 1);
    check_against_reference(&[3, 8, 7, 2], 9, 2);
    check_against_reference(&[3, 64, 64, 1], 64, 3);
    check_against_reference(&[3, 1], 16, 4);
    check_against_reference(&[7, 13, 6], 37, 5);
}

/// Central finite differences on the f32 network itself.
#[test]
fn backward_matches_finite_differences() {
    for (sizes, n, seed) in [(vec![3usize, 8, 7, 2], 9usize, 11u64), (vec![3, 64, 64, 1], 64, 12)] {
        let mut r = rng(seed);
        let mut net = Mlp::new_lecun_normal(&sizes, &mut r);
        let x = uniform_vec(&mut r, n * sizes[0], -1.5, 1.5);
        let c = uniform_vec(&mut r, n * net.out_dim(), -1.0, 1.0);
        let mut out = vec![0.0; n * net.out_dim()];
        net.forward_train(&x, &mut out);
        net.zero_grad();
        net.backward(&c);
        let analytic = net.grads().to_vec();
        // L(θ) = Σ c · out(θ), evaluated in f64 from f32 forward outputs.
        let loss = |m: &Mlp| {
            let mut o = vec![0.0; n * m.out_dim()];
            m.predict(&x, &mut o);
            o.iter()
                .zip(&c)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum::<f64>()
        };
        let h = 1e-2f32;
        let np = net.num_params();
        // Every parameter for the small net, a strided subset for the big one.
        let stride = if np > 1000 { 37 } else { 1 };
        let mut num = 0.0f64;
        let mut den = 0.0f64;
        for i in (0..np).step_by(stride) {
            let p0 = net.params()[i];
            net.params_mut()[i] = p0 + h;
            let lp = loss(&net);
            net.params_mut()[i] = p0 - h;
            let lm = loss(&net);
            net.params_mut()[i] = p0;
            let fd = (lp - lm) / (2.0 * f64::from(h));
            let a = f64::from(analytic[i]);
            num += (fd - a).powi(2);
            den += a.powi(2);
            let tol = 1e-2 * a.abs().max(fd.abs()) + 2e-3;
            assert!((fd - a).abs() <= tol, "param {i}: fd {fd} vs analytic {a}");
        }
        let rel = (num / den).sqrt();
        assert!(rel < 1e-2, "relative gradient error {rel} for {sizes:?}");
    }
}

#[test]
fn backward_accumulates_and_zero_grad_resets() {
    let mut r = rng(5);
    let mut net = Mlp::new_lecun_normal(&[3, 16, 1], &mut r);
    let x = uniform_vec(&mut r, 20 * 3, -1.0, 1.0);
    let c = uniform_vec(&mut r, 20, -1.0, 1.0);
    let mut out = vec![0.0; 20];
    net.forward_train(&x, &mut out);
    net.zero_grad();
    net.backward(&c);
    let g1 = net.grads().to_vec();
    net.backward(&c);
    for (a, b) in net.grads().iter().zip(&g1) {
        assert!((a - 2.0 * b).abs() <= 1e-6 * (1.0 + b.abs()));
    }
    net.zero_grad();
    assert!(net.grads().iter().all(|&g| g == 0.0));
}

#[test]
fn loop_kernels_agree_with_nalgebra_kernels() {
    let mut r = rng(9);
    // mm vs loops on shapes both accept, and every loop order (wide / narrow / single).
    for (n, ni, no) in [(64, 64, 64), (9, 9, 9), (17, 12, 33), (100, 64, 10), (64, 64, 9)] {
        let a = uniform_vec(&mut r, n * ni, -1.0, 1.0);
        let w = uniform_vec(&mut r, ni * no, -1.0, 1.0);
        let b = uniform_vec(&mut r, no, -1.0, 1.0);
        let dz = uniform_vec(&mut r, n * no, -1.0, 1.0);
        let (mut z1, mut z2) = (vec![0.0; n * no], vec![0.0; n * no]);
        kernels::mm::dense_forward(&a, n, ni, &w, &b, no, &mut z1);
        kernels::loops::dense_forward(&a, ni, &w, &b, no, &mut z2);
        let (mut gw1, mut gb1) = (vec![0.5; ni * no], vec![0.5; no]);
        let (mut gw2, mut gb2) = (gw1.clone(), gb1.clone());
        kernels::mm::dense_grad_params(&a, n, ni, &dz, no, &mut gw1, &mut gb1);
        kernels::loops::dense_grad_params(&a, ni, &dz, no, &mut gw2, &mut gb2);
        let (mut da1, mut da2) = (vec![9.0; n * ni], vec![9.0; n * ni]);
        kernels::mm::dense_grad_input(&dz, n, no, &w, ni, &mut da1);
        kernels::loops::dense_grad_input(&dz, no, &w, ni, &mut da2);
        for (x, y) in z1
            .iter()
            .zip(&z2)
            .chain(gw1.iter().zip(&gw2))
            .chain(gb1.iter().zip(&gb2))
            .chain(da1.iter().zip(&da2))
        {
            assert!((x - y).abs() < 1e-4, "{x} vs {y} for {n}x{ni}x{no}");
        }
    }
    for sizes in [
        vec![3usize, 64, 1],
        vec![5, 13, 2],
        vec![64, 7, 3],
        vec![9, 9, 9, 9],
        vec![2, 3],
    ] {
        check_against_reference(&sizes, 11, 99);
    }
}

#[test]
fn predict_matches_forward_train_and_forward() {
    let mut r = rng(6);
    let net0 = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut r);
    let mut net = net0.clone();
    let n = 64;
    let x = uniform_vec(&mut r, n * 3, -1.0, 1.0);
    let (mut a, mut b, mut c) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    net.forward_train(&x, &mut a);
    net0.predict(&x, &mut b);
    let mut s = MlpScratch::new();
    net0.forward(&x, &mut c, &mut s);
    assert_eq!(a, b);
    assert_eq!(a, c);
    // Empty batch is fine.
    net.forward_train(&[], &mut []);
    net.backward(&[]);
}

// ---------------------------------------------------------------- init

#[test]
fn standard_normal_moments() {
    let mut r = rng(42);
    let n = 200_000;
    let xs: Vec<f64> = (0..n).map(|_| standard_normal(&mut r)).collect();
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
    let m4 = xs.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64;
    assert!(mean.abs() < 0.01, "mean {mean}");
    assert!((var - 1.0).abs() < 0.015, "var {var}");
    assert!((m4 / (var * var) - 3.0).abs() < 0.1, "kurtosis {}", m4 / (var * var));
}

#[test]
fn lecun_normal_statistics() {
    let mut r = rng(7);
    let fan_in = 256;
    let mut w = vec![0.0f32; fan_in * 256];
    lecun_normal_fill(&mut w, fan_in, &mut r);
    let n = w.len() as f64;
    let mean = w.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = w.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / n;
    let target = 1.0 / fan_in as f64;
    assert!(mean.abs() < 4.0 * (target / n).sqrt(), "mean {mean}");
    assert!((var / target - 1.0).abs() < 0.03, "var {var} vs {target}");
    let bound = 2.0 * target.sqrt() / TRUNC_NORMAL_STD;
    let max = w.iter().fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
    assert!(max <= bound * (1.0 + 1e-6), "max {max} > bound {bound}");
    assert!(max > 0.98 * bound, "truncation edge not reached: {max} vs {bound}");
    // Through Mlp: biases zero, kernels scaled by their own fan-in.
    let net = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut r);
    for l in 0..3 {
        assert!(net.bias(l).iter().all(|&b| b == 0.0));
    }
    let k1 = net.kernel(1);
    let v1 = k1.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>() / k1.len() as f64;
    assert!((v1 * 64.0 - 1.0).abs() < 0.1, "layer-1 variance·fan_in {}", v1 * 64.0);
}

/// torch-shaped weight (n_out × n_in) from the stored kernel.
fn torch_weight(w: &[f32], n_in: usize, n_out: usize) -> Vec<Vec<f64>> {
    (0..n_out)
        .map(|j| (0..n_in).map(|k| f64::from(w[k * n_out + j])).collect())
        .collect()
}

fn assert_gram_is_scaled_identity(rows: &[Vec<f64>], gain: f64) {
    // Gram of the given vectors (rows).
    for (i, a) in rows.iter().enumerate() {
        for (j, b) in rows.iter().enumerate() {
            let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
            let want = if i == j { gain * gain } else { 0.0 };
            assert!(
                (dot - want).abs() < 2e-6 * (1.0 + gain * gain),
                "gram[{i}][{j}] = {dot}"
            );
        }
    }
}

#[test]
fn orthogonal_init_is_orthogonal() {
    let mut r = rng(8);
    for (n_in, n_out, gain) in [
        (5usize, 3usize, 2f64.sqrt()), // rows (out) < cols (in): W·Wᵀ = g²I
        (64, 64, 2f64.sqrt()),
        (3, 64, 2f64.sqrt()), // rows > cols: Wᵀ·W = g²I
        (64, 1, 0.01),
        (64, 1, 1.0),
        (7, 3, 1.0),
    ] {
        let mut w = vec![0.0f32; n_in * n_out];
        orthogonal_fill(&mut w, n_in, n_out, gain, &mut r);
        let wt = torch_weight(&w, n_in, n_out);
        if n_out <= n_in {
            assert_gram_is_scaled_identity(&wt, gain); // W·Wᵀ
        } else {
            let cols: Vec<Vec<f64>> = (0..n_in).map(|k| wt.iter().map(|row| row[k]).collect()).collect();
            assert_gram_is_scaled_identity(&cols, gain); // Wᵀ·W
        }
    }
    let net = Mlp::new_orthogonal(&[3, 64, 64, 1], 2f64.sqrt(), 0.01, &mut r);
    let last = net.kernel(2);
    let norm: f64 = last.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt();
    assert!((norm - 0.01).abs() < 1e-7, "output row norm {norm}");
    assert!(net.bias(0).iter().chain(net.bias(2)).all(|&b| b == 0.0));
}

#[test]
fn orthogonal_entries_look_like_haar() {
    // A 64×64 orthogonal matrix has entries ~ N(0, 1/64): no systematic sign or bias.
    let mut r = rng(10);
    let mut w = vec![0.0f32; 64 * 64];
    orthogonal_fill(&mut w, 64, 64, 1.0, &mut r);
    let mean = w.iter().map(|&x| f64::from(x)).sum::<f64>() / w.len() as f64;
    assert!(mean.abs() < 4.0 / 64.0 / 64.0f64.sqrt(), "mean {mean}");
    // Diagonal of W is not all positive (sign correction is w.r.t. R, not W).
    let pos = (0..64).filter(|&i| w[i * 64 + i] > 0.0).count();
    assert!((10..=54).contains(&pos), "{pos} positive diagonal entries");
}

#[test]
fn init_is_deterministic() {
    let a = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut rng(1));
    let b = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut rng(1));
    let c = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut rng(2));
    assert!(
        a.params()
            .iter()
            .zip(b.params())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_ne!(a.params(), c.params());
    let a = Mlp::new_orthogonal(&[3, 64, 64, 2], 2f64.sqrt(), 0.01, &mut rng(1));
    let b = Mlp::new_orthogonal(&[3, 64, 64, 2], 2f64.sqrt(), 0.01, &mut rng(1));
    assert!(
        a.params()
            .iter()
            .zip(b.params())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
}

// ---------------------------------------------------------------- Adam

#[test]
fn adam_first_step_by_hand() {
    // p = 1, g = 0.5, lr = 0.1: m̂ = g, v̂ = g², step = lr·g/(|g| + eps) → p = 0.9.
    for variant in [AdamVariant::Optax, AdamVariant::Torch] {
        let mut adam = Adam::new(2, 0.1, 1e-8, variant);
        let mut p = [1.0f32, -2.0];
        adam.step(&mut p, &[0.5, -4.0]);
        assert!((p[0] - 0.9).abs() < 1e-7, "{variant:?}: {}", p[0]);
        assert!((p[1] - (-1.9)).abs() < 1e-7, "{variant:?}: {}", p[1]);
        assert_eq!(adam.step_count(), 1);
    }
}

/// Two steps with a large eps, so the eps placement matters; numbers computed by hand:
/// step 1 (g = 0.5): m = 0.05, v = 2.5e-4, m̂ = 0.5, v̂ = 0.25, u = 0.5/(0.5+0.1) = 0.8333…,
///   p = 1 − 0.1·0.8333… = 0.91666…
/// step 2 (g = −1): m = 0.045 − 0.1 = −0.055, v = 2.4975e-4 + 1e-3 = 1.24975e-3,
///   m̂ = −0.055/0.19 = −0.289473…, v̂ = 1.24975e-3/1.999e-3 = 0.625187…,
///   sqrt(v̂) = 0.790688…, u = −0.289473/(0.890688) = −0.324999…, p = 0.91666 + 0.0325 = 0.949166…
#[test]
fn adam_two_steps_by_hand_large_eps() {
    let expect1 = 1.0 - 0.1 * (0.5 / 0.6);
    let mh = -0.055 / 0.19;
    let vh: f64 = 1.24975e-3 / 1.999e-3;
    let expect2 = expect1 - 0.1 * mh / (vh.sqrt() + 0.1);
    assert!((expect2 - 0.949_166).abs() < 1e-5, "hand value {expect2}");
    for variant in [AdamVariant::Optax, AdamVariant::Torch] {
        let mut adam = Adam::new(1, 0.1, 0.1, variant);
        let mut p = [1.0f32];
        adam.step(&mut p, &[0.5]);
        assert!((f64::from(p[0]) - expect1).abs() < 2e-7, "{variant:?} step 1: {}", p[0]);
        adam.step(&mut p, &[-1.0]);
        assert!((f64::from(p[0]) - expect2).abs() < 2e-7, "{variant:?} step 2: {}", p[0]);
        // The TF1 / paper "eps-hat" form (eps added to the uncorrected sqrt(v)) differs.
        let eps_hat =
            expect1 - 0.1 * (0.999f64 * 0.999).mul_add(-1.0, 1.0).sqrt() / 0.19 * -0.055 / (1.24975e-3f64.sqrt() + 0.1);
        assert!((f64::from(p[0]) - eps_hat).abs() > 1e-3);
    }
}

#[test]
fn adam_many_steps_match_f64_formula_and_set_lr() {
    let mut r = rng(3);
    let n = 50;
    let grads: Vec<Vec<f32>> = (0..30).map(|_| uniform_vec(&mut r, n, -2.0, 2.0)).collect();
    for (variant, eps) in [(AdamVariant::Optax, 1e-8), (AdamVariant::Torch, 1e-5)] {
        let mut adam = Adam::new(n, 1e-2, eps, variant);
        let mut p = vec![0.5f32; n];
        let (mut m, mut v, mut q) = (vec![0.0f64; n], vec![0.0f64; n], vec![0.5f64; n]);
        for (t, g) in grads.iter().enumerate() {
            let lr = if t < 15 { 1e-2 } else { 3e-3 };
            adam.set_lr(lr);
            adam.step(&mut p, g);
            let t1 = (t + 1) as i32;
            for i in 0..n {
                let gi = f64::from(g[i]);
                m[i] = 0.9 * m[i] + 0.1 * gi;
                v[i] = 0.999 * v[i] + 0.001 * gi * gi;
                let mh = m[i] / (1.0 - 0.9f64.powi(t1));
                let vh = v[i] / (1.0 - 0.999f64.powi(t1));
                q[i] -= lr * mh / (vh.sqrt() + eps);
            }
        }
        for i in 0..n {
            assert!(
                (f64::from(p[i]) - q[i]).abs() < 1e-5,
                "{variant:?} p[{i}] {} vs {}",
                p[i],
                q[i]
            );
        }
        assert_eq!(adam.lr(), 3e-3);
        adam.reset();
        assert_eq!(adam.step_count(), 0);
    }
}

/// Zero gradients after one real step make `m` decay by β1 per step; without the flush it
/// would pass through the subnormal range (≈ 800 steps) and stay there for ≈ 200 more.
#[test]
fn optax_adam_flushes_decaying_moments_like_xla_cpu() {
    assert_eq!(flush_subnormal(f32::MIN_POSITIVE), f32::MIN_POSITIVE);
    assert_eq!(flush_subnormal(1e-40).to_bits(), 0);
    assert_eq!(flush_subnormal(-1e-40).to_bits(), (-0.0f32).to_bits());
    assert!(flush_subnormal(f32::NAN).is_nan());
    for (variant, expect_flushed) in [(AdamVariant::Optax, true), (AdamVariant::Torch, false)] {
        let mut adam = Adam::new(1, 1e-3, 1e-8, variant);
        let mut p = [0.5f32];
        adam.step(&mut p, &[1e-3]);
        let mut saw_subnormal = false;
        for _ in 0..1000 {
            adam.step(&mut p, &[0.0]);
            saw_subnormal |= adam.moments().0[0].is_subnormal();
        }
        assert_eq!(saw_subnormal, !expect_flushed, "{variant:?}");
        if expect_flushed {
            assert_eq!(adam.moments().0[0], 0.0);
        }
    }
}

#[test]
fn clip_grad_norm_like_torch() {
    let mut g = [3.0f32, 4.0];
    let total = clip_grad_norm(&mut g, 1.0);
    assert_eq!(total, 5.0);
    let s = 1.0 / (5.0 + 1e-6f32);
    assert_eq!(g, [3.0 * s, 4.0 * s]);
    let mut g = [3.0f32, 4.0];
    assert_eq!(clip_grad_norm(&mut g, 10.0), 5.0);
    assert_eq!(g, [3.0, 4.0]);
    // Joint norm over two groups.
    let (mut a, mut b) = ([3.0f32], [4.0f32]);
    let total = clip_grad_norm_many(&mut [&mut a, &mut b], 0.5);
    assert_eq!(total, 5.0);
    assert!(((a[0] * a[0] + b[0] * b[0]).sqrt() - 0.5).abs() < 1e-6);
}

// ---------------------------------------------------------------- value function

fn pendulum_like_data(n: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut r = rng(seed);
    let mut obs = Vec::with_capacity(n * 3);
    let mut ret = Vec::with_capacity(n);
    for _ in 0..n {
        let th = (uniform_f64(&mut r) * 2.0 - 1.0) * core::f64::consts::PI;
        let thd = (uniform_f64(&mut r) * 2.0 - 1.0) * 4.0;
        obs.extend_from_slice(&[th.cos() as f32, th.sin() as f32, thd as f32]);
        ret.push(-(th * th + 0.1 * thd * thd) as f32);
    }
    (obs, ret)
}

fn mse(vf: &ValueFunction, obs: &[f32], ret: &[f32]) -> f64 {
    let mut p = vec![0.0; ret.len()];
    vf.predict(obs, &mut p);
    p.iter().zip(ret).map(|(a, b)| f64::from(a - b).powi(2)).sum::<f64>() / ret.len() as f64
}

#[test]
fn value_function_learns_smooth_target() {
    let (obs, ret) = pendulum_like_data(2048, 21);
    let mut r = rng(22);
    for arch in [ValueArch::dtpo(), ValueArch::Linear] {
        let mut vf = ValueFunction::new(3, &arch, &mut r);
        let before = mse(&vf, &obs, &ret);
        // 2048 / 64 = 32 steps per epoch, 4 epochs per call, 3 calls = 384 Adam steps.
        // lr raised from the reference 2.5e-4 so the test is short.
        vf.adam_mut().set_lr(3e-3);
        let mut losses = Vec::new();
        for _ in 0..3 {
            losses.push(vf.update_clipped(&obs, &ret, &[], None, 4, 64, &mut r));
        }
        assert_eq!(vf.adam().step_count(), 384);
        let after = mse(&vf, &obs, &ret);
        let var_y = explained_variance(&vec![0.0; ret.len()], &ret);
        eprintln!("{arch:?}: mse {before:.3} -> {after:.3}, losses {losses:?}, ev0 {var_y:.3}");
        assert!(losses[2] < losses[0]);
        match arch {
            ValueArch::Linear => assert!(after < 0.5 * before, "{before} -> {after}"),
            ValueArch::Mlp { .. } => {
                assert!(after < 0.05 * before, "{before} -> {after}");
                let mut p = vec![0.0; ret.len()];
                vf.predict(&obs, &mut p);
                let ev = explained_variance(&p, &ret);
                assert!(ev > 0.9, "explained variance {ev}");
            }
        }
    }
}

#[test]
fn value_function_reference_lr_reduces_loss() {
    // The reference hyper-parameters (lr 2.5e-4, clip None): 10 000 samples, one call.
    let (obs, ret) = pendulum_like_data(10_000, 31);
    let mut r = rng(32);
    let mut vf = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
    let before = mse(&vf, &obs, &ret);
    vf.update_clipped(&obs, &ret, &[], None, DTPO_VALUE_EPOCHS, DTPO_VALUE_MINIBATCH, &mut r);
    // 156 × 64 + 16 → 157 minibatches per epoch.
    assert_eq!(vf.adam().step_count(), 4 * 157);
    let after = mse(&vf, &obs, &ret);
    eprintln!("reference lr: mse {before:.3} -> {after:.3}");
    assert!(after < 0.7 * before, "{before} -> {after}");
}

#[test]
fn clipped_update_moves_predictions_at_most_about_clip() {
    // Reference hyper-parameters: lr 2.5e-4, 4 epochs, minibatch 64, 10 000 samples.
    let (obs, _) = pendulum_like_data(10_000, 41);
    let mut r = rng(42);
    let vf0 = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
    let mut v_old = vec![0.0; 10_000];
    vf0.predict(&obs, &mut v_old);
    // Targets far from the current predictions: all above, or ±5 by the sign of sin θ.
    let above: Vec<f32> = v_old.iter().map(|v| v + 5.0).collect();
    let mixed: Vec<f32> = v_old
        .iter()
        .zip(obs.chunks_exact(3))
        .map(|(v, o)| if o[1] > 0.0 { v + 5.0 } else { v - 5.0 })
        .collect();
    let moved = |ret: &[f32], clip: Option<f32>| {
        let mut vf = vf0.clone();
        vf.update_clipped(&obs, ret, &v_old, clip, 4, 64, &mut rng(1));
        let mut p = vec![0.0; 10_000];
        vf.predict(&obs, &mut p);
        let d: Vec<f32> = p.iter().zip(&v_old).map(|(a, b)| (a - b).abs()).collect();
        let max = d.iter().fold(0.0f32, |m, &x| m.max(x));
        let mean = d.iter().sum::<f32>() / d.len() as f32;
        let mut s = d.clone();
        s.sort_by(f32::total_cmp);
        // Signed progress toward the target.
        let toward: f32 = p
            .iter()
            .zip(&v_old)
            .zip(ret)
            .map(|((a, b), r)| (a - b) * (r - b).signum())
            .sum::<f32>()
            / d.len() as f32;
        eprintln!(
            "   median {:.3}, p90 {:.3}, mean toward target {toward:.3}",
            s[s.len() / 2],
            s[s.len() * 9 / 10]
        );
        (max, mean)
    };
    let eps = DTPO_VALUE_CLIP;
    // Coherent shift: per-sample movement stays on the order of ε (the overshoot comes from
    // shared parameters still pushed by not-yet-saturated samples, and Adam momentum)…
    let (max_c, mean_c) = moved(&above, Some(eps));
    let (max_u, mean_u) = moved(&above, None);
    eprintln!("above: clip 0.2: max |dV| {max_c:.3}, mean {mean_c:.3}; no clip: max {max_u:.3}, mean {mean_u:.3}");
    assert!(max_c < 2.0 * eps, "clipped update moved {max_c}");
    assert!(mean_c > 0.5 * eps && mean_c < 1.5 * eps, "mean move {mean_c}");
    // …while the unclipped loss moves all the way in the same call.
    assert!(mean_u > 15.0 * eps, "unclipped update moved only {mean_u}");
    // Incoherent targets: the limit is soft. A sample past V_old ± ε toward its target has
    // zero gradient, so nothing resists other samples dragging it further; still well below
    // the unclipped movement.
    let (max_c, mean_c) = moved(&mixed, Some(eps));
    let (max_u, mean_u) = moved(&mixed, None);
    eprintln!("mixed: clip 0.2: max |dV| {max_c:.3}, mean {mean_c:.3}; no clip: max {max_u:.3}, mean {mean_u:.3}");
    assert!(mean_c < 0.5 * mean_u, "mixed: clipped {mean_c} vs unclipped {mean_u}");
}

#[test]
fn update_with_zero_lr_reports_the_loss() {
    let (obs, ret) = pendulum_like_data(256, 51);
    let mut r = rng(52);
    let mut vf = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
    vf.adam_mut().set_lr(0.0);
    let mut p = vec![0.0; 256];
    vf.predict(&obs, &mut p);
    let v_old: Vec<f32> = p
        .iter()
        .enumerate()
        .map(|(i, v)| v + [-0.5, 0.1, 0.5, -0.1][i % 4])
        .collect();
    for clip in [None, Some(0.2f32)] {
        let mut d = vec![0.0; 256];
        let want = clipped_value_loss(&p, &ret, &v_old, clip, &mut d);
        let got = vf.update_clipped(&obs, &ret, &v_old, clip, 2, 64, &mut r);
        assert!(
            (f64::from(got) - want).abs() < 1e-5 * want.abs(),
            "{clip:?}: {got} vs {want}"
        );
    }
    assert!(vf.update_clipped(&obs, &ret, &v_old, None, 0, 64, &mut r).is_nan());
}

#[test]
fn clipped_loss_gradient_by_hand_and_finite_differences() {
    // V_old = 0, ε = 0.2.
    // 0: V = 0.1, R = 1   → unclipped (tie): loss term 0.81, grad 0.1 − 1 = −0.9
    // 1: V = 0.5, R = 1   → clipped larger ((0.2−1)² = 0.64 > 0.25), outside → grad 0
    // 2: V = 0.5, R = 0   → unclipped larger (0.25 > 0.04): grad 0.5
    // 3: V = −0.3, R = 0.5 → unclipped larger (0.64 > 0.49): grad −0.8
    let v = [0.1f32, 0.5, 0.5, -0.3];
    let r = [1.0f32, 1.0, 0.0, 0.5];
    let old = [0.0f32; 4];
    let mut d = [0.0f32; 4];
    let loss = clipped_value_loss(&v, &r, &old, Some(0.2), &mut d);
    let want = 0.5 * (0.81 + 0.64 + 0.25 + 0.64) / 4.0;
    assert!((loss - want).abs() < 1e-6, "{loss} vs {want}");
    let want_d = [-0.9 / 4.0, 0.0, 0.5 / 4.0, -0.8 / 4.0];
    for (a, b) in d.iter().zip(want_d) {
        assert!((a - b).abs() < 1e-6, "{d:?}");
    }
    // Unclipped.
    let loss = clipped_value_loss(&v, &r, &[], None, &mut d);
    assert!((loss - 0.5 * (0.81 + 0.25 + 0.25 + 0.64) / 4.0).abs() < 1e-6);
    // Finite differences away from kinks, random points.
    let mut g = rng(61);
    let n = 200;
    let v = uniform_vec(&mut g, n, -1.0, 1.0);
    let r = uniform_vec(&mut g, n, -1.0, 1.0);
    let old = uniform_vec(&mut g, n, -1.0, 1.0);
    let mut d = vec![0.0; n];
    clipped_value_loss(&v, &r, &old, Some(0.2), &mut d);
    let mut scratch = vec![0.0; n];
    for i in 0..n {
        let h = 1e-3f32;
        let (mut vp, mut vm) = (v.clone(), v.clone());
        vp[i] += h;
        vm[i] -= h;
        let lp = clipped_value_loss(&vp, &r, &old, Some(0.2), &mut scratch);
        let lm = clipped_value_loss(&vm, &r, &old, Some(0.2), &mut scratch);
        let fd = (lp - lm) / (2.0 * f64::from(h));
        let dv = v[i] - old[i];
        let near_kink = (dv.abs() - 0.2).abs() < 3e-3
            || ((v[i] - r[i]).abs() - (old[i] + dv.clamp(-0.2, 0.2) - r[i]).abs()).abs() < 3e-3;
        if !near_kink {
            assert!((fd - f64::from(d[i])).abs() < 1e-4, "sample {i}: fd {fd} vs {}", d[i]);
        }
    }
}

#[test]
fn value_function_is_bit_deterministic() {
    let (obs, ret) = pendulum_like_data(1000, 71);
    let run = |seed: u64| {
        let mut r = rng(seed);
        let mut vf = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
        let mut losses = Vec::new();
        for _ in 0..2 {
            let mut v_old = vec![0.0; 1000];
            vf.predict(&obs, &mut v_old);
            losses.push(
                vf.update_clipped(&obs, &ret, &v_old, Some(0.2), 4, 64, &mut r)
                    .to_bits(),
            );
        }
        let bits: Vec<u32> = vf.net().params().iter().map(|x| x.to_bits()).collect();
        (losses, bits)
    };
    let a = run(5);
    let b = run(5);
    let c = run(6);
    assert_eq!(a, b);
    assert_ne!(a.1, c.1);
}

#[test]
fn explained_variance_cases() {
    let y = [1.0f32, 2.0, 3.0, 4.0];
    assert_eq!(explained_variance(&y, &y), 1.0);
    assert!(explained_variance(&[2.5; 4], &y).abs() < 1e-12);
    // Residual y − pred = [1, 0, 0, −1]·0.5: Var = 0.125, Var[y] = 1.25 → 0.9.
    let p = [0.5f32, 2.0, 3.0, 4.5];
    assert!((explained_variance(&p, &y) - 0.9).abs() < 1e-12);
    assert!(explained_variance(&[0.0; 3], &[1.0; 3]).is_nan());
    assert!(explained_variance(&[], &[]).is_nan());
}

#[test]
fn linear_arch_is_one_dense_layer() {
    let mut r = rng(81);
    let vf = ValueFunction::new(3, &ValueArch::Linear, &mut r);
    assert_eq!(vf.net().sizes(), &[3, 1]);
    assert_eq!(vf.net().num_params(), 4);
    let w = vf.net().kernel(0).to_vec();
    let obs = [0.5f32, -1.0, 2.0];
    let mut out = [0.0f32];
    vf.predict(&obs, &mut out);
    let want = 0.5 * w[0] - w[1] + 2.0 * w[2];
    assert!((out[0] - want).abs() < 1e-6);
    assert_eq!(ValueArch::dtpo().sizes(4), vec![4, 64, 64, 1]);
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn shuffle_is_a_permutation(n in 0usize..300, seed in any::<u64>()) {
        let mut xs: Vec<usize> = (0..n).collect();
        shuffle(&mut xs, &mut rng(seed));
        let mut s = xs.clone();
        s.sort_unstable();
        prop_assert_eq!(s, (0..n).collect::<Vec<_>>());
    }

    #[test]
    fn clip_bounds_the_norm(g in proptest::collection::vec(-100f32..100.0, 1..50), max in 0.01f32..10.0) {
        let mut g = g;
        let before = g.clone();
        let total = clip_grad_norm(&mut g, max);
        let after = grad_norm_sq(&g).sqrt() as f32;
        if total > max {
            prop_assert!(after <= max * (1.0 + 1e-5));
        } else {
            prop_assert_eq!(g, before);
        }
    }

    #[test]
    fn rows_are_independent(n in 1usize..40, split in 0usize..40, seed in any::<u64>()) {
        let split = split.min(n);
        let mut r = rng(seed);
        let net = Mlp::new_lecun_normal(&[3, 16, 9, 2], &mut r);
        let x = uniform_vec(&mut r, n * 3, -2.0, 2.0);
        let mut whole = vec![0.0; n * 2];
        net.predict(&x, &mut whole);
        let mut parts = vec![0.0; n * 2];
        let (x0, x1) = x.split_at(split * 3);
        let (p0, p1) = parts.split_at_mut(split * 2);
        net.predict(x0, p0);
        net.predict(x1, p1);
        for (a, b) in whole.iter().zip(&parts) {
            prop_assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn uniform_below_in_range(bound in 1u64..1000, seed in any::<u64>()) {
        let mut r = rng(seed);
        for _ in 0..20 {
            prop_assert!(init::uniform_below(&mut r, bound) < bound);
        }
    }
}

// ---------------------------------------------------------------- benchmarks
// cargo test --release -- --ignored --nocapture bench_

/// Seconds per call: best of 7 batches of `iters / 7` calls (the machine is shared).
fn time_it<F: FnMut()>(iters: usize, mut f: F) -> f64 {
    let per = iters.div_ceil(7).max(1);
    for _ in 0..per.div_ceil(4) {
        f();
    }
    (0..7)
        .map(|_| {
            let t = std::time::Instant::now();
            for _ in 0..per {
                f();
            }
            t.elapsed().as_secs_f64() / per as f64
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
#[ignore]
fn bench_minibatch_step() {
    let mut r = rng(1);
    let mut net = Mlp::new_lecun_normal(&[3, 64, 64, 1], &mut r);
    let mut adam = Adam::new(net.num_params(), 2.5e-4, 1e-8, AdamVariant::Optax);
    let x = uniform_vec(&mut r, 64 * 3, -1.0, 1.0);
    let y = uniform_vec(&mut r, 64, -1.0, 1.0);
    let mut out = vec![0.0; 64];
    let mut d = vec![0.0; 64];
    let t_fwd = time_it(20_000, || net.forward_train(&x, &mut out));
    let t_bwd = time_it(20_000, || {
        net.zero_grad();
        net.backward(&y);
    });
    let t_adam = time_it(20_000, || {
        let (p, g) = net.params_and_grads_mut();
        adam.step(p, g);
    });
    let t_step = time_it(20_000, || {
        net.forward_train(&x, &mut out);
        clipped_value_loss(&out, &y, &[], None, &mut d);
        net.zero_grad();
        net.backward(&d);
        let (p, g) = net.params_and_grads_mut();
        adam.step(p, g);
    });
    eprintln!(
        "3-64-64-1 batch 64: forward_train {:.2} us, zero_grad+backward {:.2} us, adam {:.2} us, full step {:.2} us",
        t_fwd * 1e6,
        t_bwd * 1e6,
        t_adam * 1e6,
        t_step * 1e6
    );
}

#[test]
#[ignore]
fn bench_kernels_nalgebra_vs_loops() {
    // The kernel sequence of one forward+backward of 3-64-64-1 on batch 64 (with tanh).
    let mut r = rng(2);
    let sizes = [3usize, 64, 64, 1];
    let n = 64;
    let ws: Vec<Vec<f32>> = sizes
        .windows(2)
        .map(|w| uniform_vec(&mut r, w[0] * w[1], -0.3, 0.3))
        .collect();
    let bs: Vec<Vec<f32>> = sizes[1..].iter().map(|&o| uniform_vec(&mut r, o, -0.1, 0.1)).collect();
    let x = uniform_vec(&mut r, n * 3, -1.0, 1.0);
    let dy = uniform_vec(&mut r, n, -1.0, 1.0);
    let mut acts: Vec<Vec<f32>> = sizes[1..].iter().map(|&o| vec![0.0; n * o]).collect();
    let mut gws: Vec<Vec<f32>> = ws.iter().map(|w| vec![0.0; w.len()]).collect();
    let mut gbs: Vec<Vec<f32>> = bs.iter().map(|b| vec![0.0; b.len()]).collect();
    let mut d0 = vec![0.0f32; n * 64];
    let mut d1 = vec![0.0f32; n * 64];
    for use_loops in [false, true] {
        let t = time_it(20_000, || {
            for l in 0..3 {
                let (lo, hi) = acts.split_at_mut(l);
                let a: &[f32] = if l == 0 { &x } else { &lo[l - 1] };
                let z = &mut hi[0];
                if use_loops {
                    kernels::loops::dense_forward(a, sizes[l], &ws[l], &bs[l], sizes[l + 1], z);
                } else {
                    kernels::dense_forward(a, n, sizes[l], &ws[l], &bs[l], sizes[l + 1], z); // dispatcher
                }
                if l < 2 {
                    kernels::tanh_in_place(z);
                }
            }
            d0[..n].copy_from_slice(&dy);
            for l in (0..3).rev() {
                let (ni, no) = (sizes[l], sizes[l + 1]);
                if l < 2 {
                    kernels::tanh_backward_in_place(&mut d0[..n * no], &acts[l]);
                }
                let a: &[f32] = if l == 0 { &x } else { &acts[l - 1] };
                if use_loops {
                    kernels::loops::dense_grad_params(a, ni, &d0[..n * no], no, &mut gws[l], &mut gbs[l]);
                } else {
                    kernels::dense_grad_params(a, n, ni, &d0[..n * no], no, &mut gws[l], &mut gbs[l]);
                }
                if l > 0 {
                    if use_loops {
                        kernels::loops::dense_grad_input(&d0[..n * no], no, &ws[l], ni, &mut d1[..n * ni]);
                    } else {
                        kernels::dense_grad_input(&d0[..n * no], n, no, &ws[l], ni, &mut d1[..n * ni]);
                    }
                    core::mem::swap(&mut d0, &mut d1);
                }
            }
        });
        eprintln!(
            "forward+backward kernels ({}): {:.2} us",
            if use_loops {
                "hand loops"
            } else {
                "nalgebra/matrixmultiply"
            },
            t * 1e6
        );
    }
    // tanh: rational approximation vs std (glibc) tanhf, 64×64 values.
    let mut z = uniform_vec(&mut r, 64 * 64, -3.0, 3.0);
    let t1 = time_it(20_000, || kernels::tanh_in_place(std::hint::black_box(&mut z)));
    let t2 = time_it(20_000, || {
        for v in std::hint::black_box(&mut z).iter_mut() {
            *v = v.tanh();
        }
    });
    eprintln!(
        "tanh on 4096 values: rational {:.2} us, std {:.2} us",
        t1 * 1e6,
        t2 * 1e6
    );
}

#[test]
#[ignore]
fn bench_update_clipped_10k() {
    let (obs, ret) = pendulum_like_data(10_000, 91);
    let mut r = rng(92);
    let mut vf = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
    let mut v_old = vec![0.0; 10_000];
    let t_pred = time_it(35, || vf.predict(&obs, &mut v_old));
    let t = time_it(35, || {
        vf.update_clipped(&obs, &ret, &v_old, Some(0.2), 4, 64, &mut r);
    });
    eprintln!(
        "predict 10k: {:.2} ms; update_clipped 10k x 4 epochs (628 steps): {:.2} ms ({:.2} us/step)",
        t_pred * 1e3,
        t * 1e3,
        t * 1e6 / 628.0
    );
}

#[test]
#[ignore]
fn bench_kernel_breakdown() {
    let mut r = rng(3);
    let n = 64;
    for (ni, no) in [(3usize, 64usize), (64, 64), (64, 1)] {
        let a = uniform_vec(&mut r, n * ni, -1.0, 1.0);
        let w = uniform_vec(&mut r, ni * no, -1.0, 1.0);
        let b = uniform_vec(&mut r, no, -1.0, 1.0);
        let dz = uniform_vec(&mut r, n * no, -1.0, 1.0);
        let mut z = vec![0.0; n * no];
        let mut gw = vec![0.0; ni * no];
        let mut gb = vec![0.0; no];
        let mut da = vec![0.0; n * ni];
        let f = time_it(20_000, || kernels::dense_forward(&a, n, ni, &w, &b, no, &mut z));
        let g = time_it(20_000, || {
            kernels::dense_grad_params(&a, n, ni, &dz, no, &mut gw, &mut gb)
        });
        let i = time_it(20_000, || kernels::dense_grad_input(&dz, n, no, &w, ni, &mut da));
        let fl = time_it(20_000, || kernels::loops::dense_forward(&a, ni, &w, &b, no, &mut z));
        let gl = time_it(20_000, || {
            kernels::loops::dense_grad_params(&a, ni, &dz, no, &mut gw, &mut gb)
        });
        let il = time_it(20_000, || kernels::loops::dense_grad_input(&dz, no, &w, ni, &mut da));
        eprintln!(
            "{n}x{ni}->{no}: dispatch fwd {:.2} gw {:.2} ga {:.2} | loops fwd {:.2} gw {:.2} ga {:.2} us",
            f * 1e6,
            g * 1e6,
            i * 1e6,
            fl * 1e6,
            gl * 1e6,
            il * 1e6
        );
    }
}

#[test]
fn replaying_the_shuffled_orders_reproduces_the_update() {
    let (obs, ret) = pendulum_like_data(300, 7);
    let mut r = rng(8);
    let vf0 = ValueFunction::new(3, &ValueArch::dtpo(), &mut r);
    let mut v_old = vec![0.0; 300];
    vf0.predict(&obs, &mut v_old);
    // The orders `update_clipped` draws: each epoch shuffles the previous epoch's order.
    let mut orders = Vec::new();
    let (mut perm, mut order_rng) = ((0..300).collect::<Vec<usize>>(), rng(9));
    for _ in 0..3 {
        shuffle(&mut perm, &mut order_rng);
        orders.push(perm.clone());
    }
    let mut a = vf0.clone();
    let mut b = vf0.clone();
    let la = a.update_clipped(&obs, &ret, &v_old, Some(0.2), 3, 64, &mut rng(9));
    let lb = b.update_clipped_in_orders(&obs, &ret, &v_old, Some(0.2), &orders, 64);
    assert_eq!(la.to_bits(), lb.to_bits());
    assert_eq!(a.net().params(), b.net().params());
    // Another order gives another network, so the orders are really used.
    orders[0].swap(0, 299);
    let mut c = vf0.clone();
    c.update_clipped_in_orders(&obs, &ret, &v_old, Some(0.2), &orders, 64);
    assert_ne!(a.net().params(), c.net().params());
}

#[test]
#[should_panic(expected = "permutation")]
fn an_order_that_is_not_a_permutation_is_refused() {
    let (obs, ret) = pendulum_like_data(10, 7);
    let mut vf = ValueFunction::new(3, &ValueArch::dtpo(), &mut rng(8));
    vf.update_clipped_in_orders(&obs, &ret, &[], None, &[vec![0; 10]], 4);
}
