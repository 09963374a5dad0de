//! Adam (optax and torch flavours) and torch-style global gradient-norm clipping.

/// Which library's Adam arithmetic to reproduce.
///
/// Both add `eps` to the bias-corrected `sqrt(v̂)`, so they are equal in exact arithmetic;
/// they differ only in operation order and hence f32 rounding:
/// * `Optax` (`optax.adam`, eps_root = 0): `m̂ = m/(1−β1ᵗ)`, `v̂ = v/(1−β2ᵗ)`,
///   `p += −lr · m̂/(sqrt(v̂) + eps)`; moments `m = (1−β1)g + β1 m`, `v = (1−β2)g² + β2 v`.
///   Every intermediate is flushed to zero when subnormal, as JAX on CPU does.
/// * `Torch` (`torch.optim.Adam`, single-tensor path): `m.lerp_(g, 1−β1)`,
///   `v = v·β2 + (1−β2)·g·g`, `denom = sqrt(v)/sqrt(1−β2ᵗ) + eps`,
///   `p += (−lr/(1−β1ᵗ)) · m / denom` (bias corrections in f64, as Python floats).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AdamVariant {
    /// optax.adam (DTPO's reference uses eps = 1e-8).
    Optax,
    /// torch.optim.Adam (CleanRL passes eps = 1e-5).
    Torch,
}

/// optax.adam's default eps (used by the DTPO value network).
pub const OPTAX_EPS: f64 = 1e-8;
/// The eps CleanRL's PPO/RPO pass to torch.optim.Adam.
pub const CLEANRL_EPS: f64 = 1e-5;

/// Adam state for one flat parameter vector. Adam is element-wise, so one instance per
/// network with identical hyper-parameters and step counts is equivalent to a single torch
/// optimizer over all of them.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Adam {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    variant: AdamVariant,
    t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// Adam over `num_params` parameters with β1 = 0.9, β2 = 0.999.
    pub fn new(num_params: usize, lr: f64, eps: f64, variant: AdamVariant) -> Self {
        Self::with_betas(num_params, lr, 0.9, 0.999, eps, variant)
    }

    /// Adam with explicit betas.
    pub fn with_betas(num_params: usize, lr: f64, beta1: f64, beta2: f64, eps: f64, variant: AdamVariant) -> Self {
        Self {
            lr,
            beta1,
            beta2,
            eps,
            variant,
            t: 0,
            m: vec![0.0; num_params],
            v: vec![0.0; num_params],
        }
    }

    /// Current learning rate.
    pub fn lr(&self) -> f64 {
        self.lr
    }

    /// Set the learning rate used by subsequent steps (annealing).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// The eps in the denominator.
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// Which arithmetic is reproduced.
    pub fn variant(&self) -> AdamVariant {
        self.variant
    }

    /// Number of steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.t
    }

    /// Number of parameters this state is sized for.
    pub fn num_params(&self) -> usize {
        self.m.len()
    }

    /// Both moment vectors hold `num_params` entries (a deserialized state may not).
    pub fn is_sized_for(&self, num_params: usize) -> bool {
        self.m.len() == num_params && self.v.len() == num_params
    }

    /// First and second moment estimates.
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.m, &self.v)
    }

    /// Zero the moments and the step counter.
    pub fn reset(&mut self) {
        self.t = 0;
        self.m.fill(0.0);
        self.v.fill(0.0);
    }

    /// One Adam step: `params` updated in place from `grads`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len(), "params length != Adam size");
        assert_eq!(grads.len(), self.m.len(), "grads length != Adam size");
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        match self.variant {
            AdamVariant::Optax => {
                // jnp arithmetic on f32 leaves (Python-float hyper-parameters are weakly
                // typed, i.e. f32).
                let b1 = self.beta1 as f32;
                let b2 = self.beta2 as f32;
                let one_m_b1 = (1.0 - self.beta1) as f32;
                let one_m_b2 = (1.0 - self.beta2) as f32;
                let bc1 = (1.0 - self.beta1.powi(t)) as f32;
                let bc2 = (1.0 - self.beta2.powi(t)) as f32;
                let eps = self.eps as f32;
                let neg_lr = -(self.lr as f32);
                for (((p, &g), m), v) in params
                    .iter_mut()
                    .zip(grads)
                    .zip(self.m.iter_mut())
                    .zip(self.v.iter_mut())
                {
                    // XLA:CPU runs with FTZ and DAZ set, so the reference never sees a subnormal.
                    // Emulating that is faithful *and* fast: once the clipped value loss zeroes
                    // whole minibatches, `m` decays geometrically, and subnormal arithmetic is
                    // ~100× slower on x86 (it made late iterations 3× slower before this flush).
                    let g = flush_subnormal(g);
                    *m = flush_subnormal(one_m_b1 * g + b1 * *m);
                    *v = flush_subnormal(one_m_b2 * (g * g) + b2 * *v);
                    // No flush needed: m and v are normal or ±0 and bc1, bc2 ∈ (0, 1], so the
                    // quotients are at least as large as m and v.
                    let m_hat = *m / bc1;
                    let v_hat = *v / bc2;
                    let u = flush_subnormal(m_hat / (v_hat.sqrt() + eps));
                    *p = flush_subnormal(*p + flush_subnormal(neg_lr * u));
                }
            }
            AdamVariant::Torch => {
                let w = (1.0 - self.beta1) as f32; // lerp weight (< 0.5 branch)
                let b2 = self.beta2 as f32;
                let one_m_b2 = (1.0 - self.beta2) as f32;
                let bc1 = 1.0 - self.beta1.powi(t);
                let bc2 = 1.0 - self.beta2.powi(t);
                let neg_step = (-(self.lr / bc1)) as f32;
                let bc2_sqrt = bc2.sqrt() as f32;
                let eps = self.eps as f32;
                for (((p, &g), m), v) in params
                    .iter_mut()
                    .zip(grads)
                    .zip(self.m.iter_mut())
                    .zip(self.v.iter_mut())
                {
                    *m += w * (g - *m);
                    *v = *v * b2 + one_m_b2 * g * g;
                    let denom = v.sqrt() / bc2_sqrt + eps;
                    *p += neg_step * *m / denom;
                }
            }
        }
    }
}

/// A subnormal `x` as a zero of the same sign, anything else unchanged: what an FPU in
/// flush-to-zero / denormals-are-zero mode does (LLVM's `denormal-fp-math=preserve-sign`).
#[inline]
pub fn flush_subnormal(x: f32) -> f32 {
    // Exponent field 0 means zero or subnormal; keep only the sign bit then. Written on the
    // bits so that it vectorizes to three or four integer SIMD operations.
    let bits = x.to_bits();
    if bits & 0x7f80_0000 == 0 {
        f32::from_bits(bits & 0x8000_0000)
    } else {
        x
    }
}

/// Sum of squares of all gradients, in f64.
pub fn grad_norm_sq(grads: &[f32]) -> f64 {
    grads.iter().map(|&g| f64::from(g) * f64::from(g)).sum()
}

/// torch `clip_grad_norm_` over several gradient buffers jointly (e.g. actor and critic):
/// `total = ‖all grads‖₂`, `scale = max_norm / (total + 1e-6)`, grads multiplied by `scale`
/// only if `scale < 1`. Returns the pre-clipping total norm.
pub fn clip_grad_norm_many(groups: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let total = groups.iter().map(|g| grad_norm_sq(g)).sum::<f64>().sqrt() as f32;
    let scale = max_norm / (total + 1e-6);
    if scale < 1.0 {
        for g in groups.iter_mut() {
            for x in g.iter_mut() {
                *x *= scale;
            }
        }
    }
    total
}

/// [`clip_grad_norm_many`] for a single buffer.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    clip_grad_norm_many(&mut [grads], max_norm)
}
