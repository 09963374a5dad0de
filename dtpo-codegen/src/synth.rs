//! Deterministic random trees for tests and benchmarks: valid preorder trees of a given number of
//! leaves whose thresholds and outputs are chosen to stress a code generator (repeated and signed
//! zero thresholds, thresholds between and beyond fixed-point steps, few distinct leaf values so
//! that equal siblings occur, `-0.0` outputs).

use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ObsEncoding, TreeActions, TreeDocument};
use dtpo_core::tree::{LeafKind, Node, TreePolicy};
use serde_json::{Map, Value};

/// What to make.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomTree {
    /// The generator's seed; the same spec gives the same tree.
    pub seed: u64,
    /// Leaves (at least 1).
    pub leaves: usize,
    /// Observation dimensions (at least 1).
    pub obs_dim: usize,
    /// Continuous action dimensions, or command dimensions of a discrete tree (at least 1).
    pub act_dim: usize,
    /// `Some(k)`: a discrete tree with `k` actions (at least 1).
    pub discrete: Option<usize>,
    /// `Some`: a fixed-point tree (leaf means on its grid).
    pub fixed: Option<FixedPoint>,
    /// Thresholds mostly lie in `[-range, range]`.
    pub range: f32,
    /// How many distinct leaf outputs to draw from (small values make merges likely).
    pub distinct_outputs: usize,
    /// Record per-node sample counts.
    pub samples: bool,
}

impl Default for RandomTree {
    fn default() -> Self {
        RandomTree {
            seed: 1,
            leaves: 32,
            obs_dim: 3,
            act_dim: 1,
            discrete: None,
            fixed: None,
            range: 8.0,
            distinct_outputs: 16,
            samples: false,
        }
    }
}

/// SplitMix64: tiny, and good enough to pick tree shapes.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`, as `f32`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        (f64::from(lo) + self.unit() * (f64::from(hi) - f64::from(lo))) as f32
    }
}

/// A threshold for a split whose path already knows `lo < x <= hi` on its feature: mostly
/// inside that interval, as a fitted tree's would be, with special values (signed zeros, values
/// shared across splits, values on and between fixed-point steps) when they fall inside, and now
/// and then one outside (a split the path already decides) or beyond the range.
fn threshold(rng: &mut SplitMix64, spec: &RandomTree, pool: &[f32], lo: f32, hi: f32) -> f32 {
    let r = spec.range;
    let inside = |t: f32| lo < t && t < hi;
    let candidate = match rng.below(20) {
        0 => 0.0,
        1 => -0.0,
        2 | 3 => pool[rng.below(pool.len())],
        4 => {
            let fp = spec.fixed.unwrap_or_default();
            let step = 1.0 / f64::from(1u32 << fp.frac_bits().min(24));
            let k = (f64::from(rng.uniform(lo.max(-r), hi.min(r))) / step).round();
            (k * step + if rng.below(2) == 0 { step / 2.0 } else { 0.0 }) as f32
        }
        5 => return rng.uniform(-r, r),
        6 => return rng.uniform(-4.0 * r, 4.0 * r),
        _ => f32::NAN,
    };
    if inside(candidate) {
        candidate
    } else {
        rng.uniform(lo.max(-r), hi.min(r))
    }
}

/// Makes the tree `spec` describes.
pub fn random_tree(spec: &RandomTree) -> TreeDocument {
    let mut rng = SplitMix64::new(spec.seed);
    let leaves = spec.leaves.max(1);
    let obs_dim = spec.obs_dim.max(1);
    let act_dim = spec.act_dim.max(1);
    let pool: Vec<f32> = (0..8).map(|_| rng.uniform(-spec.range, spec.range)).collect();
    // Top-down in preorder: a node with k leaves splits them into j and k - j, j uniform in
    // 1..k; each pending node carries what its path knows, `lo[f] < x[f] <= hi[f]`.
    let mut nodes = Vec::with_capacity(2 * leaves);
    let mut n_leaves = 0u32;
    let unknown = (vec![-spec.range; obs_dim], vec![spec.range; obs_dim]);
    let mut stack = vec![(leaves, unknown)];
    while let Some((k, (lo, hi))) = stack.pop() {
        let i = nodes.len();
        if k == 1 {
            nodes.push(Node::Leaf { leaf: n_leaves });
            n_leaves += 1;
            continue;
        }
        let j = 1 + rng.below(k - 1);
        let f = rng.below(obs_dim);
        let t = threshold(&mut rng, spec, &pool, lo[f], hi[f]);
        // The right child comes after the left subtree's 2j - 1 nodes.
        nodes.push(Node::Split {
            feature: f as u32,
            threshold: t,
            left: i as u32 + 1,
            right: (i + 2 * j) as u32,
        });
        let (mut left_hi, mut right_lo) = (hi.clone(), lo.clone());
        left_hi[f] = hi[f].min(t);
        right_lo[f] = lo[f].max(t);
        stack.push((k - j, (right_lo, hi)));
        stack.push((j, (lo, left_hi)));
    }
    let (low, high) = (vec![-2.0f32; act_dim], vec![2.0f32; act_dim]);
    let (kind, action, params) = match spec.discrete {
        None => {
            // Snap to the fixed-point grid; the top of a format's range (e.g. 2.0 in Q1.30)
            // saturates and is not on the grid, so step down to the nearest value that is.
            let grid = |x: f32| match spec.fixed {
                Some(fp) => {
                    let mut v = fp.dequantize(fp.quantize(x));
                    while !fp.is_on_grid(v) && v > -2.0 {
                        v = v.next_down();
                    }
                    v
                }
                None => x,
            };
            let outputs: Vec<Vec<f32>> = (0..spec.distinct_outputs.max(1))
                .map(|k| {
                    (0..act_dim)
                        .map(|_| match k {
                            0 => -0.0,
                            1 => 0.0,
                            2 => grid(2.0),
                            _ => grid(rng.uniform(-2.0, 2.0)),
                        })
                        .collect()
                })
                .collect();
            let mut params = Vec::new();
            for _ in 0..leaves {
                params.extend_from_slice(&outputs[rng.below(outputs.len())]);
                params.extend((0..act_dim).map(|_| rng.uniform(0.05, 1.0)));
            }
            (
                LeafKind::Continuous { dim: act_dim as u32 },
                TreeActions::Continuous { low, high },
                params,
            )
        }
        Some(k) => {
            let k = k.max(1);
            let values: Vec<Vec<f32>> = (0..k)
                .map(|a| (0..act_dim).map(|d| -2.0 + 4.0 * (a + d) as f32 / k as f32).collect())
                .collect();
            let mut params = Vec::new();
            for _ in 0..leaves {
                let a = rng.below(k.min(spec.distinct_outputs.max(1)));
                let rest = if k > 1 { 0.4 / (k - 1) as f32 } else { 0.0 };
                params.extend((0..k).map(|i| if i == a { if k > 1 { 0.6 } else { 1.0 } } else { rest }));
            }
            (
                LeafKind::Discrete { n_actions: k as u32 },
                TreeActions::Discrete { values },
                params,
            )
        }
    };
    let tree = match TreePolicy::new(obs_dim, kind, nodes, params) {
        Ok(t) => t,
        Err(e) => panic!("synth made an invalid tree: {e}"),
    };
    let names: Vec<String> = (0..obs_dim).map(|i| format!("x{i}")).collect();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut doc = TreeDocument::new("Synthetic-v0", &refs, action, tree);
    if let Some(fp) = spec.fixed {
        doc.obs_encoding = ObsEncoding::Fixed(fp);
    }
    if spec.samples {
        let n = doc.tree.nodes().len();
        let mut samples = vec![0u64; n];
        for i in (0..n).rev() {
            samples[i] = match doc.tree.nodes()[i] {
                Node::Leaf { .. } => 1 + rng.below(1000) as u64,
                Node::Split { left, right, .. } => samples[left as usize] + samples[right as usize],
            };
        }
        doc.samples = Some(samples);
    }
    let mut training = Map::new();
    training.insert("algorithm".to_owned(), Value::from("synthetic"));
    training.insert("seed".to_owned(), Value::from(spec.seed));
    doc.training = training;
    doc
}

#[cfg(test)]
mod tests {
    use super::*;
    use dtpo_core::format::{ReadOptions, read_tree_json};

    #[test]
    fn random_trees_are_valid_and_round_trip() {
        for (i, leaves) in [1usize, 2, 3, 50, 700].into_iter().enumerate() {
            for discrete in [None, Some(3)] {
                let spec = RandomTree {
                    seed: i as u64,
                    leaves,
                    discrete,
                    fixed: FixedPoint::new(12),
                    samples: true,
                    ..RandomTree::default()
                };
                let doc = random_tree(&spec);
                assert_eq!(doc.tree.n_leaves(), leaves);
                let back = read_tree_json(doc.to_json().as_bytes(), ReadOptions { strict: true }).unwrap();
                assert_eq!(back, doc);
                assert_eq!(random_tree(&spec), doc);
            }
        }
    }
}
