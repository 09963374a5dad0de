//! Options resolved against one tree: which functions, in which number types, with which
//! decision structures. Both emitters (Rust, C) print a `Plan`; nothing here is
//! language-specific.

use crate::error::{CodegenError, OptionError};
use crate::ir::{Decision, Ir, Test};
use crate::layout::{InputModel, LayoutInfo, arrange};
use crate::options::{Options, Precision, valid_fn_name};
use dtpo_core::env::{Acrobot, CartPole, Env, MountainCar, MountainCarContinuous, Pendulum};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ObsEncoding, TreeActions, TreeDocument};
use dtpo_core::tree::{Leaf, Node};
use std::hash::Hash;

/// Everything an emitter needs.
#[derive(Debug)]
pub(crate) struct Plan<'a> {
    pub doc: &'a TreeDocument,
    pub options: &'a Options,
    /// The fixed-point format of the integer functions, and whether it is the tree's own.
    pub fixed: Option<(FixedPoint, bool)>,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub body: Body,
    /// The input model of the expected comparison counts, if there is one.
    pub model: Option<Model>,
    /// The layout of the `f32` function and of the integer one.
    pub float_layout: Option<LayoutInfo>,
    pub fixed_layout: Option<LayoutInfo>,
}

/// The input model: inputs uniform over the observation box, or distributed as the training
/// samples (uniform within each leaf's part of the box).
#[derive(Clone, Debug)]
pub(crate) struct Model {
    pub bounds: Vec<(f32, f32)>,
    /// The environment the bounds come from (`None`: `--obs-bounds`).
    pub env: Option<&'static str>,
    /// Weighted by the tree's `samples`.
    pub samples: bool,
}

/// The observation box of an environment dtpo-core knows, by id and feature names, when every
/// bound is finite (CartPole's velocities are not: give `--obs-bounds`, or rely on `samples`).
fn known_bounds(doc: &TreeDocument) -> Option<(Vec<(f32, f32)>, &'static str)> {
    env_bounds::<Pendulum, 3, 1>(doc)
        .or_else(|| env_bounds::<CartPole, 4, 1>(doc))
        .or_else(|| env_bounds::<Acrobot, 6, 1>(doc))
        .or_else(|| env_bounds::<MountainCar, 2, 1>(doc))
        .or_else(|| env_bounds::<MountainCarContinuous, 2, 1>(doc))
}

fn env_bounds<E, const OBS: usize, const ACT: usize>(doc: &TreeDocument) -> Option<(Vec<(f32, f32)>, &'static str)>
where
    E: Env<OBS, ACT> + Default,
{
    if doc.env != E::ID || !doc.features.iter().map(String::as_str).eq(E::FEATURES) {
        return None;
    }
    let (low, high) = E::default().observation_bounds();
    if low.iter().chain(&high).any(|b| !b.is_finite()) {
        return None;
    }
    Some((low.into_iter().zip(high).collect(), E::ID))
}

/// Whether the tree records training samples on every leaf (a leaf without them reads as 0).
fn has_samples(doc: &TreeDocument) -> bool {
    doc.samples.as_ref().is_some_and(|samples| {
        doc.tree
            .nodes()
            .iter()
            .zip(samples)
            .all(|(node, s)| matches!(node, Node::Split { .. }) || *s > 0)
    })
}

/// The decision structures, per action kind and number type.
#[derive(Debug)]
pub(crate) enum Body {
    Continuous {
        /// Leaf outputs as `f32` bits.
        float: Option<Ir<Vec<u32>>>,
        /// Leaf outputs quantized.
        fixed: Option<Ir<Vec<i32>>>,
    },
    Discrete {
        /// Leaf outputs as action indices.
        float: Option<Ir<usize>>,
        fixed: Option<Ir<usize>>,
    },
}

/// The test an `f32` function makes: every split compares (even `t = f32::MAX` sends NaN and +∞
/// right).
pub(crate) fn decide_f32(_feature: usize, t: f32) -> Decision {
    Decision::Test(Test::F32Le(t))
}

/// The integer test: `q <= threshold(t)`, which [`FixedPoint::threshold`] makes equivalent to
/// `dequantize(q) <= t`; a threshold below or at the top of the `i32` range is decided without a
/// comparison.
pub(crate) fn decide_fixed(fp: FixedPoint) -> impl Fn(usize, f32) -> Decision {
    move |_, t| {
        let q = fp.threshold(t);
        if q < i64::from(i32::MIN) {
            Decision::Right
        } else if q >= i64::from(i32::MAX) {
            Decision::Left
        } else if q == i64::from(i32::MIN) {
            Decision::Test(Test::I32EqMin)
        } else {
            Decision::Test(Test::I32Le(q as i32))
        }
    }
}

impl<'a> Plan<'a> {
    pub fn new(doc: &'a TreeDocument, options: &'a Options) -> Result<Self, CodegenError> {
        let fail = |error| CodegenError::Option {
            path: options.source.as_ref().map(|s| s.path.clone()),
            error,
        };
        if !valid_fn_name(&options.fn_name) {
            return Err(fail(OptionError::BadFnName(options.fn_name.clone())));
        }
        if let Some(bits) = options.frac_bits
            && bits > FixedPoint::MAX_FRAC_BITS
        {
            return Err(fail(OptionError::BadFracBits(u32::from(bits))));
        }
        let precision = options.precision.unwrap_or(match doc.obs_encoding {
            ObsEncoding::F32 => Precision::F32,
            ObsEncoding::Fixed(_) => Precision::Both,
        });
        let fixed = match (doc.obs_encoding, options.frac_bits) {
            (_, _) if !precision.has_fixed() => None,
            (ObsEncoding::Fixed(fp), None) => Some((fp, true)),
            (ObsEncoding::Fixed(fp), Some(bits)) if bits == fp.frac_bits() => Some((fp, true)),
            (ObsEncoding::Fixed(fp), Some(bits)) => {
                return Err(fail(OptionError::FracBitsConflict {
                    requested: bits,
                    tree: fp.frac_bits(),
                }));
            }
            (ObsEncoding::F32, bits) => {
                let bits = bits.unwrap_or(FixedPoint::DEFAULT_FRAC_BITS);
                let fp = FixedPoint::new(bits).ok_or_else(|| fail(OptionError::BadFracBits(u32::from(bits))))?;
                Some((fp, false))
            }
        };
        let obs_dim = doc.features.len();
        let model = match &options.obs_bounds {
            Some(b) if b.as_slice().len() != obs_dim => {
                return Err(fail(OptionError::ObsBoundsLength {
                    expected: obs_dim,
                    found: b.as_slice().len(),
                }));
            }
            Some(b) => Some((b.as_slice().to_vec(), None)),
            None => known_bounds(doc).map(|(b, env)| (b, Some(env))),
        }
        .map(|(bounds, env)| Model {
            bounds,
            env,
            samples: has_samples(doc),
        });
        let input = model.as_ref().map(|m| InputModel {
            bounds: &m.bounds,
            samples: if m.samples { doc.samples.as_deref() } else { None },
        });
        let (mut float_layout, mut fixed_layout) = (None, None);
        let lay = |ir, slot: &mut Option<LayoutInfo>| lay_out(ir, obs_dim, options, input.as_ref(), slot);
        let tree = &doc.tree;
        let body = match &doc.action {
            TreeActions::Continuous { .. } => {
                let mean = |leaf: usize| match tree.leaf_by_id(leaf) {
                    Some(Leaf::Continuous { mean, .. }) => mean,
                    _ => &[],
                };
                Body::Continuous {
                    float: precision.has_f32().then(|| {
                        let ir = Ir::build(
                            tree.nodes(),
                            |l| mean(l).iter().map(|x| x.to_bits()).collect(),
                            decide_f32,
                        );
                        lay_out(ir, obs_dim, options, input.as_ref(), &mut float_layout)
                    }),
                    fixed: fixed.map(|(fp, _)| {
                        let ir = Ir::build(
                            tree.nodes(),
                            |l| mean(l).iter().map(|x| fp.quantize(*x)).collect(),
                            decide_fixed(fp),
                        );
                        lay_out(ir, obs_dim, options, input.as_ref(), &mut fixed_layout)
                    }),
                }
            }
            TreeActions::Discrete { .. } => {
                let action = |leaf: usize| match tree.leaf_by_id(leaf) {
                    Some(Leaf::Discrete { action, .. }) => action,
                    _ => 0,
                };
                Body::Discrete {
                    float: precision
                        .has_f32()
                        .then(|| lay(Ir::build(tree.nodes(), action, decide_f32), &mut float_layout)),
                    fixed: fixed
                        .map(|(fp, _)| lay(Ir::build(tree.nodes(), action, decide_fixed(fp)), &mut fixed_layout)),
                }
            }
        };
        Ok(Plan {
            doc,
            options,
            fixed,
            obs_dim,
            act_dim: doc.action.command_dim(),
            body,
            model,
            float_layout,
            fixed_layout,
        })
    }

    /// Function names: (main, index, fixed, index_fixed).
    pub fn names(&self) -> Names {
        let base = &self.options.fn_name;
        Names {
            act: base.clone(),
            index: format!("{base}_index"),
            fixed: format!("{base}_fixed"),
            index_fixed: format!("{base}_index_fixed"),
        }
    }

    /// Every leaf's mean (empty for a discrete tree).
    pub fn leaf_means(&self) -> Vec<Vec<f32>> {
        let tree = self.doc.tree.as_ref();
        (0..tree.n_leaves())
            .filter_map(|l| match tree.leaf_by_id(l) {
                Some(Leaf::Continuous { mean, .. }) => Some(mean.to_vec()),
                _ => None,
            })
            .collect()
    }

    /// The comment after a leaf: its tree node(s) in the file's numbering, σ or the chosen
    /// action's probability, and its share of the training samples when recorded. `places` is
    /// [`Ir::leaf_places`] of the function: a tree leaf emitted in several places carries its
    /// whole share at each, so the comment says the share is theirs together.
    pub fn leaf_comment(&self, sources: &[usize], places: &[usize]) -> String {
        const SHOWN: usize = 6;
        let doc = self.doc;
        let tree = doc.tree.as_ref();
        let detail = |i: usize| -> String {
            let leaf = match tree.nodes().get(i) {
                Some(Node::Leaf { leaf }) => tree.leaf_by_id(*leaf as usize),
                _ => None,
            };
            match leaf {
                Some(Leaf::Continuous { std, .. }) => format!("σ {}", f32_list(std)),
                Some(Leaf::Discrete { action, probs }) => {
                    format!("p {}", crate::lit::decimal(probs.get(action).copied().unwrap_or(0.0)))
                }
                None => String::new(),
            }
        };
        let id = |i: usize| doc.source_ids.get(i).copied().unwrap_or(i as u32);
        let mut text = if let [only] = sources {
            format!("node {}, {}", id(*only), detail(*only))
        } else {
            let details: Vec<String> = sources.iter().map(|i| detail(*i)).collect();
            let all_same = details.windows(2).all(|w| w[0] == w[1]);
            let mut parts: Vec<String> = sources
                .iter()
                .take(SHOWN)
                .zip(&details)
                .map(|(i, d)| {
                    if all_same {
                        id(*i).to_string()
                    } else {
                        format!("{} ({d})", id(*i))
                    }
                })
                .collect();
            if sources.len() > SHOWN {
                parts.push(format!("+{} more", sources.len() - SHOWN));
            }
            let mut t = format!("nodes {}", parts.join(", "));
            if all_same && let Some(d) = details.first() {
                t.push_str(&format!(", {d}"));
            }
            t
        };
        if let Some(samples) = &doc.samples
            && let Some(root) = samples.first().copied().filter(|r| *r > 0)
        {
            let here: u64 = sources.iter().filter_map(|i| samples.get(*i)).sum();
            text.push_str(&format!(", {:.1}% of samples", 100.0 * here as f64 / root as f64));
            let most = sources.iter().map(|i| places.get(*i).copied().unwrap_or(0)).max();
            match (sources, most) {
                ([_], Some(k)) if k > 1 => text.push_str(&format!(" over its {k} places")),
                (_, Some(k)) if k > 1 => text.push_str(" over all places of these nodes"),
                _ => {}
            }
        }
        text
    }
}

/// Applies the layout option to one function's trained structure, recording what was done.
fn lay_out<L: Clone + Eq + Hash>(
    ir: Ir<L>,
    obs_dim: usize,
    options: &Options,
    input: Option<&InputModel<'_>>,
    slot: &mut Option<LayoutInfo>,
) -> Ir<L> {
    let (ir, info) = arrange(ir, obs_dim, options.layout, input);
    *slot = Some(info);
    ir
}

/// The generated functions' names.
#[derive(Clone, Debug)]
pub(crate) struct Names {
    pub act: String,
    pub index: String,
    pub fixed: String,
    pub index_fixed: String,
}

/// `0.5` or `[0.5, 0.25]`.
fn f32_list(values: &[f32]) -> String {
    match values {
        [one] => crate::lit::decimal(*one),
        _ => {
            let items: Vec<String> = values.iter().map(|v| crate::lit::decimal(*v)).collect();
            format!("[{}]", items.join(", "))
        }
    }
}
