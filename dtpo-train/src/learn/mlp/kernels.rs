//! Dense-layer kernels on row-major batches.
//!
//! Layouts (all row-major): a batch `a` is `n × n_in`, a kernel `w` is `n_in × n_out` (Flax's
//! `Dense` kernel layout, the transpose of torch's `Linear.weight`), a bias is `n_out`, and a
//! layer output `z` is `n × n_out`. Read as column-major (nalgebra's convention) these buffers
//! are `aᵀ` (`n_in × n`), `wᵀ` = torch's weight (`n_out × n_in`) and `zᵀ` (`n_out × n`), so
//! every product is a plain `gemm` on zero-copy nalgebra views, which nalgebra hands to
//! `matrixmultiply` (runtime-dispatched AVX-512/FMA/AVX/SSE2 micro-kernels, picked once per
//! process, so results are bit-reproducible on a given machine).
//!
//! Products with any dimension ≤ [`SMALL`] (the 3-wide input layer, the 1-wide output layer,
//! tiny batches) use the hand-written loops in [`loops`] instead. That is also required for
//! soundness: nalgebra 0.35's own small-matrix fallback (`gemv` → `axcpy_uninit`) loops over
//! the raw slice length of a strided vector and indexes out of bounds for the transposed
//! views used here, so it must never be reached (nalgebra takes the `matrixmultiply` path when
//! all dimensions exceed 5; `SMALL` is larger).

use nalgebra::{DMatrixView, DMatrixViewMut};

/// Products with `min(m, k, n) <= SMALL` go to [`loops`].
pub(crate) const SMALL: usize = 8;

/// `z = a · w + b` for a batch of `n` rows.
pub(crate) fn dense_forward(a: &[f32], n: usize, n_in: usize, w: &[f32], b: &[f32], n_out: usize, z: &mut [f32]) {
    if n.min(n_in).min(n_out) <= SMALL {
        loops::dense_forward(a, n_in, w, b, n_out, z);
    } else {
        mm::dense_forward(a, n, n_in, w, b, n_out, z);
    }
}

/// `gw += aᵀ · dz` and `gb += Σ_rows dz`.
pub(crate) fn dense_grad_params(
    a: &[f32],
    n: usize,
    n_in: usize,
    dz: &[f32],
    n_out: usize,
    gw: &mut [f32],
    gb: &mut [f32],
) {
    if n.min(n_in).min(n_out) <= SMALL {
        loops::dense_grad_params(a, n_in, dz, n_out, gw, gb);
    } else {
        mm::dense_grad_params(a, n, n_in, dz, n_out, gw, gb);
    }
}

/// `da = dz · wᵀ` (overwrites `da`).
pub(crate) fn dense_grad_input(dz: &[f32], n: usize, n_out: usize, w: &[f32], n_in: usize, da: &mut [f32]) {
    if n.min(n_in).min(n_out) <= SMALL {
        loops::dense_grad_input(dz, n_out, w, n_in, da);
    } else {
        mm::dense_grad_input(dz, n, n_out, w, n_in, da);
    }
}

/// nalgebra views → `matrixmultiply`. Callers guarantee every dimension exceeds [`SMALL`].
pub(crate) mod mm {
    use super::*;

    /// `z = a · w + b` for a batch of `n` rows.
    pub(crate) fn dense_forward(a: &[f32], n: usize, n_in: usize, w: &[f32], b: &[f32], n_out: usize, z: &mut [f32]) {
        debug_assert_eq!(a.len(), n * n_in);
        debug_assert_eq!(w.len(), n_in * n_out);
        debug_assert_eq!(b.len(), n_out);
        debug_assert_eq!(z.len(), n * n_out);
        assert!(n.min(n_in).min(n_out) > SMALL, "small product must not reach nalgebra");
        for row in z.chunks_exact_mut(n_out) {
            row.copy_from_slice(b);
        }
        let wt = DMatrixView::from_slice(w, n_out, n_in);
        let at = DMatrixView::from_slice(a, n_in, n);
        let mut zt = DMatrixViewMut::from_slice(z, n_out, n);
        zt.gemm(1.0, &wt, &at, 1.0);
    }

    /// `gw += aᵀ · dz` and `gb += Σ_rows dz`.
    pub(crate) fn dense_grad_params(
        a: &[f32],
        n: usize,
        n_in: usize,
        dz: &[f32],
        n_out: usize,
        gw: &mut [f32],
        gb: &mut [f32],
    ) {
        debug_assert_eq!(a.len(), n * n_in);
        debug_assert_eq!(dz.len(), n * n_out);
        debug_assert_eq!(gw.len(), n_in * n_out);
        debug_assert_eq!(gb.len(), n_out);
        assert!(n.min(n_in).min(n_out) > SMALL, "small product must not reach nalgebra");
        let dzt = DMatrixView::from_slice(dz, n_out, n);
        let a_rows = DMatrixView::from_slice_with_strides(a, n, n_in, n_in, 1);
        let mut gwt = DMatrixViewMut::from_slice(gw, n_out, n_in);
        gwt.gemm(1.0, &dzt, &a_rows, 1.0);
        for row in dz.chunks_exact(n_out) {
            for (g, &d) in gb.iter_mut().zip(row) {
                *g += d;
            }
        }
    }

    /// `da = dz · wᵀ` (overwrites `da`).
    pub(crate) fn dense_grad_input(dz: &[f32], n: usize, n_out: usize, w: &[f32], n_in: usize, da: &mut [f32]) {
        debug_assert_eq!(dz.len(), n * n_out);
        debug_assert_eq!(w.len(), n_in * n_out);
        debug_assert_eq!(da.len(), n * n_in);
        assert!(n.min(n_in).min(n_out) > SMALL, "small product must not reach nalgebra");
        let w_in_out = DMatrixView::from_slice_with_strides(w, n_in, n_out, n_out, 1);
        let dzt = DMatrixView::from_slice(dz, n_out, n);
        let mut dat = DMatrixViewMut::from_slice(da, n_in, n);
        dat.gemm(1.0, &w_in_out, &dzt, 0.0);
    }
}

/// Hand-written loops (same layouts), written so the compiler vectorises the inner loops.
/// Layers with fewer than [`loops::NARROW`] outputs (the value/actor heads) take a dot-product
/// order instead of the axpy order, which for them would be a serial dependency chain.
pub(crate) mod loops {
    /// Output widths below this use the "narrow" loop orders.
    pub(crate) const NARROW: usize = 8;

    /// Dot product with 8 independent partial sums (fixed summation order).
    #[inline]
    fn dot(x: &[f32], y: &[f32]) -> f32 {
        let mut acc = [0.0f32; 8];
        let mut xc = x.chunks_exact(8);
        let mut yc = y.chunks_exact(8);
        for (x8, y8) in (&mut xc).zip(&mut yc) {
            for l in 0..8 {
                acc[l] += x8[l] * y8[l];
            }
        }
        let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for (&a, &b) in xc.remainder().iter().zip(yc.remainder()) {
            s += a * b;
        }
        s
    }

    /// Strided dot product: `Σ_k x[k] · y[k * stride]`.
    #[inline]
    fn dot_strided(x: &[f32], y: &[f32], stride: usize) -> f32 {
        let mut acc = [0.0f32; 4];
        let mut xc = x.chunks_exact(4);
        let mut k = 0;
        for x4 in &mut xc {
            for l in 0..4 {
                acc[l] += x4[l] * y[(k + l) * stride];
            }
            k += 4;
        }
        let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
        for &a in xc.remainder() {
            s += a * y[k * stride];
            k += 1;
        }
        s
    }

    #[inline]
    fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
        for (yy, &xx) in y.iter_mut().zip(x) {
            *yy += alpha * xx;
        }
    }

    pub(crate) fn dense_forward(a: &[f32], n_in: usize, w: &[f32], b: &[f32], n_out: usize, z: &mut [f32]) {
        let rows = a.chunks_exact(n_in).zip(z.chunks_exact_mut(n_out));
        if n_out == 1 {
            for (arow, zrow) in rows {
                zrow[0] = b[0] + dot(arow, w);
            }
        } else if n_out < NARROW {
            for (arow, zrow) in rows {
                for (j, zz) in zrow.iter_mut().enumerate() {
                    *zz = b[j] + dot_strided(arow, &w[j..], n_out);
                }
            }
        } else {
            for (arow, zrow) in rows {
                zrow.copy_from_slice(b);
                for (&x, wrow) in arow.iter().zip(w.chunks_exact(n_out)) {
                    axpy(x, wrow, zrow);
                }
            }
        }
    }

    pub(crate) fn dense_grad_params(a: &[f32], n_in: usize, dz: &[f32], n_out: usize, gw: &mut [f32], gb: &mut [f32]) {
        let rows = a.chunks_exact(n_in).zip(dz.chunks_exact(n_out));
        if n_out == 1 {
            for (arow, drow) in rows {
                axpy(drow[0], arow, gw);
                gb[0] += drow[0];
            }
        } else if n_out < NARROW {
            for (arow, drow) in rows {
                for (j, &d) in drow.iter().enumerate() {
                    for (g, &x) in gw[j..].iter_mut().step_by(n_out).zip(arow) {
                        *g += d * x;
                    }
                    gb[j] += d;
                }
            }
        } else {
            for (arow, drow) in rows {
                for (&x, gwrow) in arow.iter().zip(gw.chunks_exact_mut(n_out)) {
                    axpy(x, drow, gwrow);
                }
                for (g, &d) in gb.iter_mut().zip(drow) {
                    *g += d;
                }
            }
        }
    }

    pub(crate) fn dense_grad_input(dz: &[f32], n_out: usize, w: &[f32], n_in: usize, da: &mut [f32]) {
        let rows = dz.chunks_exact(n_out).zip(da.chunks_exact_mut(n_in));
        if n_out == 1 {
            for (drow, darow) in rows {
                for (o, &ww) in darow.iter_mut().zip(w) {
                    *o = drow[0] * ww;
                }
            }
        } else if n_out < NARROW {
            for (drow, darow) in rows {
                for (o, wrow) in darow.iter_mut().zip(w.chunks_exact(n_out)) {
                    let mut s = 0.0;
                    for (&d, &ww) in drow.iter().zip(wrow) {
                        s += d * ww;
                    }
                    *o = s;
                }
            }
        } else {
            for (drow, darow) in rows {
                for (o, wrow) in darow.iter_mut().zip(w.chunks_exact(n_out)) {
                    *o = dot(drow, wrow);
                }
            }
        }
    }
}

#[allow(clippy::excessive_precision)]
mod tanh_coef {
    pub(super) const CLAMP: f32 = 7.90531110763549805;
    pub(super) const TINY: f32 = 0.0004;
    pub(super) const A1: f32 = 4.89352455891786e-03;
    pub(super) const A3: f32 = 6.37261928875436e-04;
    pub(super) const A5: f32 = 1.48572235717979e-05;
    pub(super) const A7: f32 = 5.12229709037114e-08;
    pub(super) const A9: f32 = -8.60467152213735e-11;
    pub(super) const A11: f32 = 2.00018790482477e-13;
    pub(super) const A13: f32 = -2.76076847742355e-16;
    pub(super) const B0: f32 = 4.89352518554385e-03;
    pub(super) const B2: f32 = 2.26843463243900e-03;
    pub(super) const B4: f32 = 1.18534705686654e-04;
    pub(super) const B6: f32 = 1.19825839466702e-06;
}
use tanh_coef::*;

/// tanh(x) in f32, max abs error ~3e-7 versus the exact value (see tests).
#[inline(always)]
pub(crate) fn tanh_f32(x: f32) -> f32 {
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    p *= c;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    let r = p / q;
    if x.abs() < TINY { x } else { r }
}

/// In-place tanh over a buffer.
#[inline]
pub(crate) fn tanh_in_place(z: &mut [f32]) {
    for v in z {
        *v = tanh_f32(*v);
    }
}

/// `dh ← dh ⊙ (1 − h²)` (tanh derivative from the stored post-activation `h`).
#[inline]
pub(crate) fn tanh_backward_in_place(dh: &mut [f32], h: &[f32]) {
    for (d, &y) in dh.iter_mut().zip(h) {
        *d *= 1.0 - y * y;
    }
}
