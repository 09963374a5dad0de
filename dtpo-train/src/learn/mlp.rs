//! Small fully connected networks for the value functions and PPO/RPO baselines.
//!
//! * [`Mlp`]: `tanh` hidden layers, linear output, f32, batched forward/backward on
//!   row-major buffers, flat parameter/gradient vectors.
//! * Initialisers: Flax `lecun_normal` ([`Mlp::new_lecun_normal`]) and CleanRL's
//!   `layer_init` orthogonal ([`Mlp::new_orthogonal`]); samplers in [`init`].
//! * [`Adam`] (optax or torch arithmetic) and [`clip_grad_norm`].
//! * [`ValueFunction`]: DTPO's critic with the clipped value loss, and
//!   [`explained_variance`].
//!
//! Everything is single-threaded and deterministic: for a given seed and machine the results
//! are bit-identical run to run. (Across machines the matrix products may differ in the last
//! bits, because `matrixmultiply` picks AVX-512/FMA/AVX/SSE2 kernels at run time.)
//!
//! # Parameter layout
//! `params()` is the concatenation, layer by layer, of the kernel (row-major `n_in × n_out`,
//! i.e. Flax's `Dense` kernel, the transpose of torch's `Linear.weight`) followed by the bias
//! (`n_out`). `grads()` has the same layout.
//!
//! # Kernels and speed
//! Products whose dimensions all exceed 8 (the 64 × 64 hidden layer at batch 64) go through
//! nalgebra views to `matrixmultiply` (AVX-512/FMA kernels picked at run time); narrower ones
//! (the 3-wide input layer, the 1-wide head, batches of ≤ 8 rows) use hand-written loops.
//! Measured on this machine (release, 3-64-64-1, batch 64, shared 2-core box, best of 7):
//! the 64 × 64 products take ~5.5 µs each through `matrixmultiply` versus 22–42 µs as
//! auto-vectorised loops (this crate is compiled for baseline x86-64, so the loops only get
//! SSE2 and no FMA). A full minibatch step (forward + loss + backward + Adam) is ~37 µs;
//! `ValueFunction::update_clipped` on 10 000 samples × 4 epochs (628 steps) ~24 ms. `tanh`
//! is Eigen/XLA's rational approximation (≈ 8 µs of the step; glibc `tanhf` is ~7× slower).
//! `matrixmultiply` allocates its packing buffer inside each call; this module itself does
//! not allocate per minibatch step.
//!
//! Because small batches take the loop kernels, a row's output can differ in the last bits
//! between a batch of ≤ 8 rows and a larger one; for a given batch it is always the same.

pub mod adam;
pub mod init;
mod kernels;
pub mod value;

#[cfg(test)]
mod tests;

use rand_core::Rng;

pub use adam::{
    Adam, AdamVariant, CLEANRL_EPS, OPTAX_EPS, clip_grad_norm, clip_grad_norm_many, flush_subnormal, grad_norm_sq,
};
pub use init::{standard_normal, truncated_standard_normal};
pub use value::{ValueArch, ValueFunction, clipped_value_loss, explained_variance};

/// Offsets of one layer inside the flat parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layer {
    n_in: usize,
    n_out: usize,
    w: usize,
    b: usize,
}

impl Layer {
    fn w_range(&self) -> core::ops::Range<usize> {
        self.w..self.w + self.n_in * self.n_out
    }
    fn b_range(&self) -> core::ops::Range<usize> {
        self.b..self.b + self.n_out
    }
}

/// Activations kept by [`Mlp::forward_train`] for [`Mlp::backward`]. Buffers only grow.
#[derive(Debug, Clone, Default)]
struct TrainCache {
    /// Batch size of the cached forward pass (`None` before the first one).
    n: Option<usize>,
    /// `[input | out_0 | out_1 | …]`, each segment `n × width`; hidden outputs post-tanh.
    acts: Vec<f32>,
    /// Start of each segment in `acts` (`layers + 1` entries, plus the end).
    seg: Vec<usize>,
    /// Ping-pong gradient buffers, `n × max_width` each.
    d0: Vec<f32>,
    d1: Vec<f32>,
}

/// Reusable buffers for the inference-only [`Mlp::forward`].
#[derive(Debug, Clone, Default)]
pub struct MlpScratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl MlpScratch {
    /// Empty scratch; grows on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Rows per chunk in [`Mlp::predict`] (bounds its scratch memory).
const PREDICT_CHUNK: usize = 1024;

/// Fully connected network: `tanh` after every layer but the last, linear output.
#[derive(Debug, Clone)]
pub struct Mlp {
    sizes: Vec<usize>,
    layers: Vec<Layer>,
    params: Vec<f32>,
    grads: Vec<f32>,
    cache: TrainCache,
}

impl Mlp {
    /// All parameters zero. `sizes = [n_in, hidden…, n_out]`, at least two entries, all > 0.
    /// `[d, 1]` is a linear model (one Dense layer on the raw input).
    pub fn zeros(sizes: &[usize]) -> Self {
        assert!(sizes.len() >= 2, "an Mlp needs at least input and output sizes");
        assert!(sizes.iter().all(|&s| s > 0), "layer sizes must be positive");
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        let mut off = 0;
        for win in sizes.windows(2) {
            let (n_in, n_out) = (win[0], win[1]);
            layers.push(Layer {
                n_in,
                n_out,
                w: off,
                b: off + n_in * n_out,
            });
            off += n_in * n_out + n_out;
        }
        Self {
            sizes: sizes.to_vec(),
            layers,
            params: vec![0.0; off],
            grads: vec![0.0; off],
            cache: TrainCache::default(),
        }
    }

    /// Build from a flat parameter vector in [`Mlp::params`] layout.
    pub fn from_params(sizes: &[usize], params: &[f32]) -> Self {
        let mut m = Self::zeros(sizes);
        assert_eq!(params.len(), m.params.len(), "parameter vector has the wrong length");
        m.params.copy_from_slice(params);
        m
    }

    /// Flax `nn.Dense` default init: kernels `lecun_normal` (truncated normal, see
    /// [`init::lecun_normal_fill`]), biases 0. Layers are drawn in order, each kernel in
    /// memory order.
    pub fn new_lecun_normal<R: Rng + ?Sized>(sizes: &[usize], rng: &mut R) -> Self {
        let mut m = Self::zeros(sizes);
        for l in m.layers.clone() {
            init::lecun_normal_fill(&mut m.params[l.w_range()], l.n_in, rng);
        }
        m
    }

    /// CleanRL `layer_init`: torch `orthogonal_` kernels (see [`init::orthogonal_fill`]) with
    /// `hidden_gain` on every layer but the last and `output_gain` on the last, biases 0.
    /// CleanRL: critic `(√2, 1.0)`, actor mean `(√2, 0.01)`.
    pub fn new_orthogonal<R: Rng + ?Sized>(sizes: &[usize], hidden_gain: f64, output_gain: f64, rng: &mut R) -> Self {
        let mut m = Self::zeros(sizes);
        let last = m.layers.len() - 1;
        for (i, l) in m.layers.clone().into_iter().enumerate() {
            let gain = if i == last { output_gain } else { hidden_gain };
            init::orthogonal_fill(&mut m.params[l.w_range()], l.n_in, l.n_out, gain, rng);
        }
        m
    }

    /// `[n_in, hidden…, n_out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Number of Dense layers.
    pub fn num_layers(&self) -> usize {
        self.layers.len()
    }

    /// Total number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// Flat parameters (layout in the module docs).
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// Flat parameters, mutable.
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Accumulated gradients (same layout as `params`).
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// Accumulated gradients, mutable (e.g. for [`clip_grad_norm`]).
    pub fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    /// Parameters (mutable) and gradients together, for an optimizer step.
    pub fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        (&mut self.params, &mut self.grads)
    }

    /// Zero the gradient accumulator.
    pub fn zero_grad(&mut self) {
        self.grads.fill(0.0);
    }

    /// Layer `l`'s kernel, row-major `n_in × n_out` (`w[k * n_out + j]`: input k → output j).
    pub fn kernel(&self, l: usize) -> &[f32] {
        &self.params[self.layers[l].w_range()]
    }

    /// Layer `l`'s kernel, mutable.
    pub fn kernel_mut(&mut self, l: usize) -> &mut [f32] {
        let r = self.layers[l].w_range();
        &mut self.params[r]
    }

    /// Layer `l`'s bias.
    pub fn bias(&self, l: usize) -> &[f32] {
        &self.params[self.layers[l].b_range()]
    }

    /// Layer `l`'s bias, mutable.
    pub fn bias_mut(&mut self, l: usize) -> &mut [f32] {
        let r = self.layers[l].b_range();
        &mut self.params[r]
    }

    fn max_width(&self) -> usize {
        self.sizes.iter().copied().max().unwrap_or(0)
    }

    fn batch_len(&self, input: &[f32], out: &[f32]) -> usize {
        let (d_in, d_out) = (self.in_dim(), self.out_dim());
        assert_eq!(input.len() % d_in, 0, "input length is not a multiple of in_dim");
        let n = input.len() / d_in;
        assert_eq!(out.len(), n * d_out, "output buffer must be n × out_dim");
        n
    }

    /// Inference forward pass for a batch: `input` is row-major `n × in_dim`, `out` is
    /// `n × out_dim`. Uses `scratch` for the hidden activations (no allocation once it has
    /// grown to the batch size). Does not touch the training cache.
    pub fn forward(&self, input: &[f32], out: &mut [f32], scratch: &mut MlpScratch) {
        let n = self.batch_len(input, out);
        let cap = n * self.max_width();
        if scratch.a.len() < cap {
            scratch.a.resize(cap, 0.0);
            scratch.b.resize(cap, 0.0);
        }
        let last = self.layers.len() - 1;
        let (mut src, mut dst) = (&mut scratch.a, &mut scratch.b);
        for (i, l) in self.layers.iter().enumerate() {
            let w = &self.params[l.w_range()];
            let b = &self.params[l.b_range()];
            let a: &[f32] = if i == 0 { input } else { &src[..n * l.n_in] };
            if i == last {
                kernels::dense_forward(a, n, l.n_in, w, b, l.n_out, out);
            } else {
                let z = &mut dst[..n * l.n_out];
                kernels::dense_forward(a, n, l.n_in, w, b, l.n_out, z);
                kernels::tanh_in_place(z);
                core::mem::swap(&mut src, &mut dst);
            }
        }
    }

    /// [`Mlp::forward`] with a temporary scratch, processing 1024-row chunks
    /// (allocates once per call; meant for whole-dataset prediction, not inner loops).
    pub fn predict(&self, input: &[f32], out: &mut [f32]) {
        let n = self.batch_len(input, out);
        let mut scratch = MlpScratch::new();
        let (d_in, d_out) = (self.in_dim(), self.out_dim());
        let mut start = 0;
        while start < n {
            let end = (start + PREDICT_CHUNK).min(n);
            self.forward(
                &input[start * d_in..end * d_in],
                &mut out[start * d_out..end * d_out],
                &mut scratch,
            );
            start = end;
        }
    }

    /// Training forward pass: like [`Mlp::forward`] but keeps the activations for
    /// [`Mlp::backward`]. Buffers are reused (no allocation after the largest batch).
    pub fn forward_train(&mut self, input: &[f32], out: &mut [f32]) {
        let n = self.batch_len(input, out);
        let Self {
            layers,
            params,
            cache,
            sizes,
            ..
        } = self;
        cache.seg.clear();
        let mut off = 0;
        for &s in sizes.iter() {
            cache.seg.push(off);
            off += n * s;
        }
        cache.seg.push(off);
        if cache.acts.len() < off {
            cache.acts.resize(off, 0.0);
        }
        cache.acts[..n * sizes[0]].copy_from_slice(input);
        let last = layers.len() - 1;
        for (i, l) in layers.iter().enumerate() {
            let (lo, hi) = cache.acts.split_at_mut(cache.seg[i + 1]);
            let a = &lo[cache.seg[i]..];
            let z = &mut hi[..n * l.n_out];
            kernels::dense_forward(a, n, l.n_in, &params[l.w_range()], &params[l.b_range()], l.n_out, z);
            if i != last {
                kernels::tanh_in_place(z);
            }
        }
        out.copy_from_slice(&cache.acts[cache.seg[layers.len()]..cache.seg[layers.len() + 1]]);
        cache.n = Some(n);
    }

    /// Backward pass for the batch of the last [`Mlp::forward_train`]: `d_out` is
    /// dLoss/dOutput (`n × out_dim`). Gradients are *added* to [`Mlp::grads`] (call
    /// [`Mlp::zero_grad`] first for a fresh minibatch).
    pub fn backward(&mut self, d_out: &[f32]) {
        let max_w = self.max_width();
        let Self {
            layers,
            params,
            grads,
            cache,
            ..
        } = self;
        let n = cache.n.expect("backward called before forward_train");
        let last = layers.len() - 1;
        assert_eq!(d_out.len(), n * layers[last].n_out, "d_out must be n × out_dim");
        let cap = n * max_w;
        if cache.d0.len() < cap {
            cache.d0.resize(cap, 0.0);
            cache.d1.resize(cap, 0.0);
        }
        let (mut cur, mut nxt) = (&mut cache.d0, &mut cache.d1);
        cur[..d_out.len()].copy_from_slice(d_out);
        for i in (0..layers.len()).rev() {
            let l = layers[i];
            let dz = &mut cur[..n * l.n_out];
            if i != last {
                let h = &cache.acts[cache.seg[i + 1]..cache.seg[i + 2]];
                kernels::tanh_backward_in_place(dz, h);
            }
            let dz: &[f32] = dz;
            let a = &cache.acts[cache.seg[i]..cache.seg[i + 1]];
            let (gw, gb) = grads[l.w..l.b + l.n_out].split_at_mut(l.n_in * l.n_out);
            kernels::dense_grad_params(a, n, l.n_in, dz, l.n_out, gw, gb);
            if i > 0 {
                let da = &mut nxt[..n * l.n_in];
                kernels::dense_grad_input(dz, n, l.n_out, &params[l.w_range()], l.n_in, da);
                core::mem::swap(&mut cur, &mut nxt);
            }
        }
    }
}
