//! Exact scikit-learn-compatible multi-output CART regression trees.
//!
//! [`fit_regression_tree`] grows the same tree as scikit-learn 1.2.x
//! `DecisionTreeRegressor(criterion="squared_error", splitter="best", max_features=None,
//! min_impurity_decrease=0.0, min_weight_fraction_leaf=0.0)` with the same
//! `max_leaf_nodes`, `max_depth`, `min_samples_split`, `min_samples_leaf` and integer
//! `random_state`, fitted on float32 `X` and float64 `y`:
//!
//! * growth: best-first (a max-heap on impurity improvement, moved exactly like libstdc++'s
//!   `push_heap`/`pop_heap`) when `max_leaf_nodes` is set, sklearn's depth-first stack order
//!   otherwise; node ids are creation order in both cases, as in `tree_.children_left`;
//! * split search: `BestSplitter.node_split`, including the Fisher–Yates feature visiting
//!   order drawn from sklearn's xorshift `rand_r` seeded with
//!   `RandomState(random_state).randint(0, RAND_R_MAX)` (see [`sklearn_rand_r_state`]), the
//!   constant-feature bookkeeping (carried from parent to children depth-first, reset per node
//!   best-first), `FEATURE_THRESHOLD = 1e-7` (added in float32), and the threshold
//!   `x[p-1]/2 + x[p]/2` in double with its fallback to `x[p-1]`;
//! * criterion: `MSE` — impurity = mean over outputs of the population variance, the proxy
//!   improvement, `children_impurity` and `impurity_improvement` evaluated with the same
//!   floating-point expressions; a node is a leaf when `n < min_samples_split`,
//!   `n < 2 * min_samples_leaf`, `depth >= max_depth`, `impurity <= f64::EPSILON`, or it has
//!   no valid split / `improvement + EPSILON < 0`.
//!
//! Unlike sklearn, each feature is sorted once per fit and the sorted orders are partitioned
//! stably into the children, so no per-node sorting or allocation happens. The node sample
//! order that sklearn's sums run over is mimicked (sorted by the last feature sklearn sorted,
//! then sklearn's in-place partition), which makes every sum bit-identical to sklearn's
//! except where tied feature values (which sklearn's introsort leaves in an unspecified order)
//! change the order of a floating-point summation.
//!
//! Thresholds: [`CartNode::Split::threshold_f64`] is sklearn's double threshold, and
//! [`CartNode::Split::threshold`] is the largest `f32` not above it, so that for every `f32`
//! `x`, `x <= threshold` ⟺ `(x as f64) <= threshold_f64`: trees evaluated in `f32` route
//! every sample exactly as sklearn does.

mod heap;
mod rng;
#[cfg(test)]
mod tests;

pub use rng::sklearn_rand_r_state;

use std::fmt;

/// `EPSILON` of `sklearn/tree/_tree.pyx` (`np.finfo('double').eps`).
const EPSILON: f64 = f64::EPSILON;
/// `FEATURE_THRESHOLD` of `sklearn/tree/_splitter.pyx` (a float32).
const FEATURE_THRESHOLD: f32 = 1e-7;
/// `min_impurity_decrease` (fixed at sklearn's default).
const MIN_IMPURITY_DECREASE: f64 = 0.0;

/// Hyperparameters, named after sklearn's `DecisionTreeRegressor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CartParams {
    /// Grow best-first with at most this many leaves (>= 2); `None`: depth-first.
    pub max_leaf_nodes: Option<usize>,
    /// Maximum depth (>= 1; the root has depth 0); `None`: unlimited.
    pub max_depth: Option<usize>,
    /// Minimum number of samples to split a node (>= 2; default 2).
    pub min_samples_split: usize,
    /// Minimum number of samples in each leaf (>= 1; default 1).
    pub min_samples_leaf: usize,
    /// sklearn's integer `random_state` (only decides the feature visiting order, hence
    /// which of several features with exactly equal improvement wins).
    pub random_state: u32,
}

impl Default for CartParams {
    fn default() -> Self {
        CartParams {
            max_leaf_nodes: None,
            max_depth: None,
            min_samples_split: 2,
            min_samples_leaf: 1,
            random_state: 0,
        }
    }
}

/// One node of a [`RegressionTree`]; children always have larger indices than their parent.
#[derive(Debug, Clone, PartialEq)]
pub enum CartNode {
    /// Internal node: rows with `row[feature] <= threshold` (false for NaN) go to `left`.
    Split {
        /// Feature index.
        feature: usize,
        /// Largest `f32` that is `<= threshold_f64`.
        threshold: f32,
        /// sklearn's threshold (`tree_.threshold`).
        threshold_f64: f64,
        /// Index of the left child in [`RegressionTree::nodes`].
        left: usize,
        /// Index of the right child in [`RegressionTree::nodes`].
        right: usize,
        /// Number of training samples reaching the node.
        n_samples: usize,
        /// Impurity (mean over outputs of the variance of `y`) as sklearn records it.
        impurity: f64,
    },
    /// Leaf node.
    Leaf {
        /// Per-output mean of `y` over the training samples in the leaf (`n_outputs` long).
        value: Vec<f64>,
        /// Number of training samples in the leaf.
        n_samples: usize,
        /// Impurity as sklearn records it.
        impurity: f64,
    },
}

impl CartNode {
    /// Number of training samples reaching the node.
    pub fn n_samples(&self) -> usize {
        match self {
            CartNode::Split { n_samples, .. } | CartNode::Leaf { n_samples, .. } => *n_samples,
        }
    }

    /// The node's impurity.
    pub fn impurity(&self) -> f64 {
        match self {
            CartNode::Split { impurity, .. } | CartNode::Leaf { impurity, .. } => *impurity,
        }
    }

    /// Whether the node is a leaf.
    pub fn is_leaf(&self) -> bool {
        matches!(self, CartNode::Leaf { .. })
    }
}

/// A fitted regression tree; `nodes[0]` is the root.
#[derive(Debug, Clone, PartialEq)]
pub struct RegressionTree {
    /// Nodes in sklearn's creation order.
    pub nodes: Vec<CartNode>,
    /// Number of input features.
    pub n_features: usize,
    /// Number of outputs (length of every leaf value).
    pub n_outputs: usize,
}

impl RegressionTree {
    /// Index of the leaf that `row` falls into (`row[feature] <= threshold` goes left, NaN
    /// goes right). Panics if `row` is shorter than a feature index used by the tree.
    pub fn apply(&self, row: &[f32]) -> usize {
        let mut i = 0;
        loop {
            match &self.nodes[i] {
                CartNode::Split {
                    feature,
                    threshold,
                    left,
                    right,
                    ..
                } => i = if row[*feature] <= *threshold { *left } else { *right },
                CartNode::Leaf { .. } => return i,
            }
        }
    }

    /// The value (per-output mean) of the leaf that `row` falls into.
    pub fn predict(&self, row: &[f32]) -> &[f64] {
        match &self.nodes[self.apply(row)] {
            CartNode::Leaf { value, .. } => value,
            CartNode::Split { .. } => unreachable!("apply returns leaves"),
        }
    }

    /// Number of leaves.
    pub fn n_leaves(&self) -> usize {
        self.nodes.iter().filter(|n| n.is_leaf()).count()
    }

    /// Depth of the deepest leaf (a single-leaf tree has depth 0).
    pub fn depth(&self) -> usize {
        let mut depth = vec![0usize; self.nodes.len()];
        let mut max = 0;
        for (i, node) in self.nodes.iter().enumerate() {
            if let CartNode::Split { left, right, .. } = node {
                depth[*left] = depth[i] + 1;
                depth[*right] = depth[i] + 1;
                max = max.max(depth[i] + 1);
            }
        }
        max
    }
}

/// Why a tree could not be fitted.
#[derive(Debug, Clone, PartialEq)]
pub enum CartError {
    /// `n_features` or `n_outputs` is zero.
    ZeroDimension(&'static str),
    /// No samples.
    NoSamples,
    /// Inconsistent slice lengths.
    ShapeMismatch {
        /// Which input.
        what: &'static str,
        /// Its length.
        len: usize,
        /// What it should be (or be a multiple of, for `x`).
        expected: usize,
    },
    /// A NaN or infinite value in `x` or `y`.
    NonFinite {
        /// `"x"` or `"y"`.
        what: &'static str,
        /// Flat index of the value.
        index: usize,
    },
    /// More than `u32::MAX` samples.
    TooManySamples(usize),
    /// A hyperparameter out of sklearn's accepted range.
    InvalidParam {
        /// Parameter name.
        name: &'static str,
        /// Accepted range.
        requirement: &'static str,
    },
}

impl fmt::Display for CartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CartError::ZeroDimension(what) => write!(f, "{what} must be at least 1"),
            CartError::NoSamples => write!(f, "no training samples"),
            CartError::ShapeMismatch { what, len, expected } => {
                if *what == "x" {
                    write!(f, "x has length {len}, not a multiple of n_features = {expected}")
                } else {
                    write!(f, "{what} has length {len}, expected {expected}")
                }
            }
            CartError::NonFinite { what, index } => {
                write!(f, "{what}[{index}] is not finite")
            }
            CartError::TooManySamples(n) => write!(f, "{n} samples is more than u32::MAX"),
            CartError::InvalidParam { name, requirement } => {
                write!(f, "invalid {name}: must be {requirement}")
            }
        }
    }
}

impl std::error::Error for CartError {}

/// Largest `f32` that is `<= t` (round toward −∞), so that for every `f32` `x`,
/// `x <= f32_threshold_below(t)` ⟺ `(x as f64) <= t`. `t` must not be NaN.
pub fn f32_threshold_below(t: f64) -> f32 {
    let r = t as f32;
    if f64::from(r) > t { r.next_down() } else { r }
}

/// Fits a tree with a fresh [`CartWorkspace`]; see [`CartWorkspace::fit`].
pub fn fit_regression_tree(
    x: &[f32],
    n_features: usize,
    y: &[f64],
    n_outputs: usize,
    params: &CartParams,
) -> Result<RegressionTree, CartError> {
    CartWorkspace::default().fit(x, n_features, y, n_outputs, params)
}

/// Reusable buffers for [`CartWorkspace::fit`]: after the first fit of a given size, fitting
/// allocates only the returned tree.
#[derive(Debug, Default, Clone)]
pub struct CartWorkspace {
    /// Per feature `f`, `sorted_idx[f*n..(f+1)*n]`: sample ids; every node's samples are a
    /// contiguous range `[start, end)` sorted by feature `f`.
    sorted_idx: Vec<u32>,
    /// The feature values matching `sorted_idx`.
    sorted_x: Vec<f32>,
    /// sklearn's `samples` array (the order its sums run over).
    samples: Vec<u32>,
    goes_left: Vec<bool>,
    tmp_idx: Vec<u32>,
    tmp_x: Vec<f32>,
    keys: Vec<u64>,
    keys_tmp: Vec<u64>,
    /// `recip[k] = 1 / k`.
    recip: Vec<f64>,
    features: Vec<usize>,
    constant_features: Vec<usize>,
    sum_total: Vec<f64>,
    sum_left: Vec<f64>,
    sum_right: Vec<f64>,
    raw: Vec<RawNode>,
    values: Vec<f64>,
    frontier: Vec<FrontierRecord>,
    stack: Vec<StackRecord>,
}

#[derive(Debug, Clone, Copy)]
struct RawNode {
    n_samples: usize,
    impurity: f64,
    /// `(feature, threshold)` of a split node.
    split: Option<(usize, f64)>,
    left: usize,
    right: usize,
}

/// sklearn's `SplitRecord` for a found split.
#[derive(Debug, Clone, Copy)]
struct SplitRecord {
    feature: usize,
    pos: usize,
    threshold: f64,
    improvement: f64,
    impurity_left: f64,
    impurity_right: f64,
}

/// sklearn's `FrontierRecord` (plus the split itself).
#[derive(Debug, Clone, Copy)]
struct FrontierRecord {
    node_id: usize,
    start: usize,
    end: usize,
    depth: usize,
    split: Option<SplitRecord>,
}

impl FrontierRecord {
    fn improvement(&self) -> f64 {
        self.split.map_or(0.0, |s| s.improvement)
    }
}

impl heap::Keyed for FrontierRecord {
    fn key(&self) -> f64 {
        self.improvement()
    }
}

/// sklearn's `StackRecord`.
#[derive(Debug, Clone, Copy)]
struct StackRecord {
    start: usize,
    end: usize,
    depth: usize,
    parent: Option<usize>,
    is_left: bool,
    impurity: f64,
    n_constant_features: usize,
}

impl CartWorkspace {
    /// Creates an empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fits a regression tree on `x` (row-major `n × n_features`, float32) and `y`
    /// (row-major `n × n_outputs`, float64); see the module documentation for the exact
    /// semantics.
    pub fn fit(
        &mut self,
        x: &[f32],
        n_features: usize,
        y: &[f64],
        n_outputs: usize,
        params: &CartParams,
    ) -> Result<RegressionTree, CartError> {
        let n = validate(x, n_features, y, n_outputs, params)?;
        let mut b = Builder {
            ws: self,
            x,
            y,
            n,
            nf: n_features,
            no: n_outputs,
            min_samples_leaf: params.min_samples_leaf,
            min_samples_split: params.min_samples_split.max(params.min_samples_leaf.saturating_mul(2)),
            max_depth: params.max_depth.unwrap_or(i32::MAX as usize),
            rand_state: sklearn_rand_r_state(params.random_state),
            sq_sum_total: 0.0,
        };
        b.init();
        match params.max_leaf_nodes {
            Some(max_leaf_nodes) => b.build_best_first(max_leaf_nodes),
            None => b.build_depth_first(),
        }
        Ok(b.finish())
    }
}

fn validate(
    x: &[f32],
    n_features: usize,
    y: &[f64],
    n_outputs: usize,
    params: &CartParams,
) -> Result<usize, CartError> {
    if n_features == 0 {
        return Err(CartError::ZeroDimension("n_features"));
    }
    if n_outputs == 0 {
        return Err(CartError::ZeroDimension("n_outputs"));
    }
    if !x.len().is_multiple_of(n_features) {
        return Err(CartError::ShapeMismatch {
            what: "x",
            len: x.len(),
            expected: n_features,
        });
    }
    let n = x.len() / n_features;
    if n == 0 {
        return Err(CartError::NoSamples);
    }
    if n > u32::MAX as usize {
        return Err(CartError::TooManySamples(n));
    }
    if n.checked_mul(n_outputs) != Some(y.len()) {
        return Err(CartError::ShapeMismatch {
            what: "y",
            len: y.len(),
            expected: n.saturating_mul(n_outputs),
        });
    }
    if let Some(index) = x.iter().position(|v| !v.is_finite()) {
        return Err(CartError::NonFinite { what: "x", index });
    }
    if let Some(index) = y.iter().position(|v| !v.is_finite()) {
        return Err(CartError::NonFinite { what: "y", index });
    }
    if params.max_leaf_nodes.is_some_and(|m| m < 2) {
        return Err(CartError::InvalidParam {
            name: "max_leaf_nodes",
            requirement: ">= 2",
        });
    }
    if params.max_depth == Some(0) {
        return Err(CartError::InvalidParam {
            name: "max_depth",
            requirement: ">= 1",
        });
    }
    if params.min_samples_split < 2 {
        return Err(CartError::InvalidParam {
            name: "min_samples_split",
            requirement: ">= 2",
        });
    }
    if params.min_samples_leaf < 1 {
        return Err(CartError::InvalidParam {
            name: "min_samples_leaf",
            requirement: ">= 1",
        });
    }
    Ok(n)
}

/// Maps an `f32` to a `u32` whose unsigned order is the float order (−0 before +0).
#[inline]
fn ordered_bits(v: f32) -> u32 {
    let b = v.to_bits();
    if b & 0x8000_0000 != 0 { !b } else { b | 0x8000_0000 }
}

/// Stable LSD radix sort of `keys` by their upper 32 bits (11-bit digits; passes in which
/// every key has the same digit are skipped). `tmp` is scratch space.
fn radix_sort_by_high_u32(keys: &mut Vec<u64>, tmp: &mut Vec<u64>) {
    const BITS: u32 = 11;
    const BUCKETS: usize = 1 << BITS;
    const PASSES: usize = 3;
    let n = keys.len();
    let mut counts = [[0usize; BUCKETS]; PASSES];
    let digit = |k: u64, pass: usize| ((k >> (32 + BITS * pass as u32)) as usize) & (BUCKETS - 1);
    for &k in keys.iter() {
        for (pass, c) in counts.iter_mut().enumerate() {
            c[digit(k, pass)] += 1;
        }
    }
    tmp.clear();
    tmp.resize(n, 0);
    for (pass, c) in counts.iter_mut().enumerate() {
        if c.contains(&n) {
            continue;
        }
        let mut sum = 0;
        for v in c.iter_mut() {
            let count = *v;
            *v = sum;
            sum += count;
        }
        for &k in keys.iter() {
            let d = digit(k, pass);
            tmp[c[d]] = k;
            c[d] += 1;
        }
        std::mem::swap(keys, tmp);
    }
}

/// Inverse of [`ordered_bits`].
#[inline]
fn from_ordered_bits(u: u32) -> f32 {
    f32::from_bits(if u & 0x8000_0000 != 0 { u & 0x7FFF_FFFF } else { !u })
}

struct Builder<'a> {
    ws: &'a mut CartWorkspace,
    x: &'a [f32],
    y: &'a [f64],
    n: usize,
    nf: usize,
    no: usize,
    min_samples_leaf: usize,
    min_samples_split: usize,
    max_depth: usize,
    /// sklearn's `rand_r_state`.
    rand_state: u32,
    /// `sq_sum_total` of the current node.
    sq_sum_total: f64,
}

impl Builder<'_> {
    /// Presorts every feature and resets the per-fit state (sklearn's `Splitter.init`).
    fn init(&mut self) {
        let (n, nf, no, x) = (self.n, self.nf, self.no, self.x);
        let ws = &mut *self.ws;
        ws.sorted_idx.resize(n * nf, 0);
        ws.sorted_x.resize(n * nf, 0.0);
        for f in 0..nf {
            ws.keys.clear();
            ws.keys
                .extend((0..n).map(|i| (u64::from(ordered_bits(x[i * nf + f])) << 32) | i as u64));
            radix_sort_by_high_u32(&mut ws.keys, &mut ws.keys_tmp);
            let idx = &mut ws.sorted_idx[f * n..(f + 1) * n];
            let xs = &mut ws.sorted_x[f * n..(f + 1) * n];
            for (p, &k) in ws.keys.iter().enumerate() {
                idx[p] = k as u32;
                xs[p] = from_ordered_bits((k >> 32) as u32);
            }
        }
        if ws.recip.len() <= n {
            let from = ws.recip.len();
            ws.recip.extend((from..=n).map(|k| 1.0 / k as f64));
        }
        ws.samples.clear();
        ws.samples.extend(0..n as u32);
        ws.goes_left.clear();
        ws.goes_left.resize(n, false);
        ws.tmp_idx.resize(n, 0);
        ws.tmp_x.resize(n, 0.0);
        ws.features.clear();
        ws.features.extend(0..nf);
        ws.constant_features.clear();
        ws.constant_features.resize(nf, 0);
        for v in [&mut ws.sum_total, &mut ws.sum_left, &mut ws.sum_right] {
            v.clear();
            v.resize(no, 0.0);
        }
        ws.raw.clear();
        ws.values.clear();
        ws.frontier.clear();
        ws.stack.clear();
    }

    /// sklearn's `RegressionCriterion.init` over `samples[start..end]`.
    fn node_reset(&mut self, start: usize, end: usize) {
        let no = self.no;
        let ws = &mut *self.ws;
        let sum_total = &mut ws.sum_total[..no];
        sum_total.fill(0.0);
        let mut sq = 0.0;
        for &s in &ws.samples[start..end] {
            let row = &self.y[s as usize * no..][..no];
            for (st, &v) in sum_total.iter_mut().zip(row) {
                *st += v;
                sq += v * v;
            }
        }
        self.sq_sum_total = sq;
    }

    /// `MSE.node_impurity` of the current node.
    fn node_impurity(&self, n_node: usize) -> f64 {
        let w = n_node as f64;
        let mut imp = self.sq_sum_total / w;
        for &s in &self.ws.sum_total[..self.no] {
            let m = s / w;
            imp -= m * m;
        }
        imp / self.no as f64
    }

    /// Appends a node (sklearn's `Tree._add_node` plus `node_value`) and returns its id.
    fn add_node(
        &mut self,
        parent: Option<(usize, bool)>,
        impurity: f64,
        n_samples: usize,
        split: Option<(usize, f64)>,
    ) -> usize {
        let ws = &mut *self.ws;
        let id = ws.raw.len();
        ws.raw.push(RawNode {
            n_samples,
            impurity,
            split,
            left: usize::MAX,
            right: usize::MAX,
        });
        if let Some((p, is_left)) = parent {
            if is_left {
                ws.raw[p].left = id;
            } else {
                ws.raw[p].right = id;
            }
        }
        let w = n_samples as f64;
        for k in 0..self.no {
            ws.values.push(ws.sum_total[k] / w);
        }
        id
    }

    /// Whether a node is a leaf before any split search.
    fn is_leaf_a_priori(&self, n_node: usize, depth: usize, impurity: f64) -> bool {
        depth >= self.max_depth
            || n_node < self.min_samples_split
            || n_node < self.min_samples_leaf.saturating_mul(2)
            || impurity <= EPSILON
    }

    /// sklearn's `DepthFirstTreeBuilder.build`.
    fn build_depth_first(&mut self) {
        self.ws.stack.push(StackRecord {
            start: 0,
            end: self.n,
            depth: 0,
            parent: None,
            is_left: false,
            impurity: f64::INFINITY,
            n_constant_features: 0,
        });
        let mut first = true;
        while let Some(rec) = self.ws.stack.pop() {
            let n_node = rec.end - rec.start;
            self.node_reset(rec.start, rec.end);
            let impurity = if first {
                first = false;
                self.node_impurity(n_node)
            } else {
                rec.impurity
            };
            let mut n_constant = rec.n_constant_features;
            let mut split = None;
            if !self.is_leaf_a_priori(n_node, rec.depth, impurity) {
                split = self
                    .node_split(rec.start, rec.end, impurity, &mut n_constant)
                    .filter(|s| s.improvement + EPSILON >= MIN_IMPURITY_DECREASE);
            }
            let parent = rec.parent.map(|p| (p, rec.is_left));
            let id = self.add_node(parent, impurity, n_node, split.map(|s| (s.feature, s.threshold)));
            if let Some(s) = split {
                self.partition_sorted(rec.start, rec.end, s.pos, s.feature);
                let child = |start, end, is_left, impurity| StackRecord {
                    start,
                    end,
                    depth: rec.depth + 1,
                    parent: Some(id),
                    is_left,
                    impurity,
                    n_constant_features: n_constant,
                };
                self.ws.stack.push(child(s.pos, rec.end, false, s.impurity_right));
                self.ws.stack.push(child(rec.start, s.pos, true, s.impurity_left));
            }
        }
    }

    /// sklearn's `BestFirstTreeBuilder.build`.
    fn build_best_first(&mut self, max_leaf_nodes: usize) {
        let mut max_split_nodes = max_leaf_nodes - 1;
        let root = self.add_split_node(0, self.n, f64::INFINITY, None, 0);
        heap::push(&mut self.ws.frontier, root);
        while let Some(rec) = heap::pop(&mut self.ws.frontier) {
            let split = match rec.split {
                Some(s) if max_split_nodes > 0 => s,
                _ => {
                    // Not expandable: the node stays (or becomes) a leaf.
                    self.ws.raw[rec.node_id].split = None;
                    continue;
                }
            };
            max_split_nodes -= 1;
            self.partition_sorted(rec.start, rec.end, split.pos, split.feature);
            let left = self.add_split_node(
                rec.start,
                split.pos,
                split.impurity_left,
                Some((rec.node_id, true)),
                rec.depth + 1,
            );
            let right = self.add_split_node(
                split.pos,
                rec.end,
                split.impurity_right,
                Some((rec.node_id, false)),
                rec.depth + 1,
            );
            heap::push(&mut self.ws.frontier, left);
            heap::push(&mut self.ws.frontier, right);
        }
    }

    /// sklearn's `BestFirstTreeBuilder._add_split_node`.
    fn add_split_node(
        &mut self,
        start: usize,
        end: usize,
        impurity: f64,
        parent: Option<(usize, bool)>,
        depth: usize,
    ) -> FrontierRecord {
        let n_node = end - start;
        self.node_reset(start, end);
        let impurity = if parent.is_none() {
            self.node_impurity(n_node)
        } else {
            impurity
        };
        let mut split = None;
        if !self.is_leaf_a_priori(n_node, depth, impurity) {
            let mut n_constant = 0;
            split = self
                .node_split(start, end, impurity, &mut n_constant)
                .filter(|s| s.improvement + EPSILON >= MIN_IMPURITY_DECREASE);
        }
        let node_id = self.add_node(parent, impurity, n_node, split.map(|s| (s.feature, s.threshold)));
        FrontierRecord {
            node_id,
            start,
            end,
            depth,
            split,
        }
    }

    /// sklearn's `BestSplitter.node_split` on the node `[start, end)` whose sums
    /// `node_reset` computed.
    fn node_split(
        &mut self,
        start: usize,
        end: usize,
        impurity: f64,
        n_constant_features: &mut usize,
    ) -> Option<SplitRecord> {
        let (n, nf, no) = (self.n, self.nf, self.no);
        let m = end - start;
        let max_features = nf;
        let msl = self.min_samples_leaf;
        let ws = &mut *self.ws;

        let mut best: Option<(usize, usize, f64)> = None; // (feature, pos, threshold)
        let mut best_proxy = f64::NEG_INFINITY;
        let mut f_i = nf;
        let mut n_visited = 0;
        let mut n_found = 0;
        let mut n_drawn = 0;
        let n_known = *n_constant_features;
        let mut n_total = n_known;
        // The last feature whose sort changed sklearn's sample order.
        let mut order_source = None;

        while f_i > n_total && (n_visited < max_features || n_visited <= n_found + n_drawn) {
            n_visited += 1;
            let mut f_j = rng::rand_int(n_drawn, f_i - n_found, &mut self.rand_state);
            if f_j < n_known {
                ws.features.swap(n_drawn, f_j);
                n_drawn += 1;
                continue;
            }
            f_j += n_found;
            let feature = ws.features[f_j];
            let seg = feature * n + start..feature * n + end;
            let xs = &ws.sorted_x[seg.clone()];
            if xs[m - 1] != xs[0] {
                order_source = Some(feature);
            }
            if xs[m - 1] <= xs[0] + FEATURE_THRESHOLD {
                ws.features.swap(f_j, n_total);
                n_found += 1;
                n_total += 1;
                continue;
            }
            f_i -= 1;
            ws.features.swap(f_i, f_j);

            let idx = &ws.sorted_idx[seg];
            let input = ScanInput {
                xs,
                idx,
                y: self.y,
                sum_total: &ws.sum_total[..no],
                min_samples_leaf: msl,
                recip: &ws.recip,
            };
            let found = match no {
                1 => scan::<1>(&input, &mut best_proxy),
                2 => scan::<2>(&input, &mut best_proxy),
                3 => scan::<3>(&input, &mut best_proxy),
                _ => scan_dyn(&input, &mut ws.sum_left, &mut best_proxy),
            };
            if let Some((p, threshold)) = found {
                best = Some((feature, start + p, threshold));
            }
        }

        let result =
            best.map(|(feature, pos, threshold)| {
                // The samples going left are the first `pos - start` in the split feature's order
                // (exactly those with x <= threshold). `goes_left` keeps this until the node is
                // expanded: no other node's split touches these samples before then.
                let sorted = &ws.sorted_idx[feature * n..(feature + 1) * n];
                for &s in &sorted[start..pos] {
                    ws.goes_left[s as usize] = true;
                }
                for &s in &sorted[pos..end] {
                    ws.goes_left[s as usize] = false;
                }
                debug_assert!(sorted[start..end].iter().enumerate().all(|(q, &s)| {
                    (f64::from(self.x[s as usize * nf + feature]) <= threshold) == (start + q < pos)
                }));
                // sklearn's samples are sorted by the last feature it sorted, then partitioned
                // in place by swapping.
                if let Some(src) = order_source {
                    ws.samples[start..end].copy_from_slice(&ws.sorted_idx[src * n + start..src * n + end]);
                }
                let samples = &mut ws.samples;
                let (mut p, mut partition_end) = (start, end);
                while p < partition_end {
                    if ws.goes_left[samples[p] as usize] {
                        p += 1;
                    } else {
                        partition_end -= 1;
                        samples.swap(p, partition_end);
                    }
                }
                debug_assert_eq!(p, pos);

                // criterion.reset(); criterion.update(pos); children_impurity(); improvement.
                let sum_total = &ws.sum_total[..no];
                let sum_left = &mut ws.sum_left[..no];
                let sum_right = &mut ws.sum_right[..no];
                let y = self.y;
                let mut sq_left = 0.0;
                let forward = pos - start <= end - pos;
                if forward {
                    sum_left.fill(0.0);
                } else {
                    sum_left.copy_from_slice(sum_total);
                    for &s in samples[pos..end].iter().rev() {
                        for (sl, &v) in sum_left.iter_mut().zip(&y[s as usize * no..][..no]) {
                            *sl -= v;
                        }
                    }
                }
                for &s in &samples[start..pos] {
                    for (sl, &v) in sum_left.iter_mut().zip(&y[s as usize * no..][..no]) {
                        if forward {
                            *sl += v;
                        }
                        sq_left += v * v;
                    }
                }
                for k in 0..no {
                    sum_right[k] = sum_total[k] - sum_left[k];
                }
                let sq_right = self.sq_sum_total - sq_left;
                let w_left = (pos - start) as f64;
                let w_right = (end - pos) as f64;
                let w_node = m as f64;
                let mut impurity_left = sq_left / w_left;
                let mut impurity_right = sq_right / w_right;
                for k in 0..no {
                    let ml = sum_left[k] / w_left;
                    let mr = sum_right[k] / w_right;
                    impurity_left -= ml * ml;
                    impurity_right -= mr * mr;
                }
                impurity_left /= no as f64;
                impurity_right /= no as f64;
                let improvement = (w_node / n as f64)
                    * (impurity - (w_right / w_node * impurity_right) - (w_left / w_node * impurity_left));
                SplitRecord {
                    feature,
                    pos,
                    threshold,
                    improvement,
                    impurity_left,
                    impurity_right,
                }
            });

        // Constant-feature bookkeeping for sibling and child nodes.
        ws.features[..n_known].copy_from_slice(&ws.constant_features[..n_known]);
        ws.constant_features[n_known..n_total].copy_from_slice(&ws.features[n_known..n_total]);
        *n_constant_features = n_total;
        result
    }

    /// Stable partition of every feature's sorted range `[start, end)` into the children of
    /// a split on `feature` at `pos`.
    fn partition_sorted(&mut self, start: usize, end: usize, pos: usize, feature: usize) {
        let n = self.n;
        let ws = &mut *self.ws;
        // Set by this node's `node_split`.
        let goes_left = &ws.goes_left;
        for f in (0..self.nf).filter(|&f| f != feature) {
            let idx = &mut ws.sorted_idx[f * n + start..f * n + end];
            let xs = &mut ws.sorted_x[f * n + start..f * n + end];
            // Branch-free: write each entry to both places, advance one of the two cursors.
            let (mut l, mut r) = (0, 0);
            let (tmp_idx, tmp_x) = (&mut ws.tmp_idx[..], &mut ws.tmp_x[..]);
            for q in 0..idx.len() {
                let (s, v) = (idx[q], xs[q]);
                let g = usize::from(goes_left[s as usize]);
                idx[l] = s;
                xs[l] = v;
                tmp_idx[r] = s;
                tmp_x[r] = v;
                l += g;
                r += 1 - g;
            }
            debug_assert_eq!(l, pos - start);
            idx[l..].copy_from_slice(&ws.tmp_idx[..r]);
            xs[l..].copy_from_slice(&ws.tmp_x[..r]);
        }
    }

    fn finish(self) -> RegressionTree {
        let no = self.no;
        let ws = self.ws;
        let nodes = ws
            .raw
            .iter()
            .enumerate()
            .map(|(i, r)| match r.split {
                Some((feature, threshold)) => CartNode::Split {
                    feature,
                    threshold: f32_threshold_below(threshold),
                    threshold_f64: threshold,
                    left: r.left,
                    right: r.right,
                    n_samples: r.n_samples,
                    impurity: r.impurity,
                },
                None => CartNode::Leaf {
                    value: ws.values[i * no..(i + 1) * no].to_vec(),
                    n_samples: r.n_samples,
                    impurity: r.impurity,
                },
            })
            .collect();
        RegressionTree {
            nodes,
            n_features: self.nf,
            n_outputs: no,
        }
    }
}

/// One feature of one node, for [`scan`].
#[derive(Clone, Copy)]
struct ScanInput<'a> {
    /// The node's feature values, sorted.
    xs: &'a [f32],
    /// The matching sample ids.
    idx: &'a [u32],
    /// All targets, row-major.
    y: &'a [f64],
    /// Per-output sum of `y` over the node.
    sum_total: &'a [f64],
    min_samples_leaf: usize,
    /// `recip[k] = 1 / k`.
    recip: &'a [f64],
}

/// sklearn's `MSE.proxy_impurity_improvement`, `pl / nl + pr / nr`, if it is larger than
/// `best`. The two divisions are only evaluated when an estimate from the precomputed
/// reciprocals `recip[k] = 1 / k` (within a few ulps of the exact value, and every term is
/// non-negative) is within a relative 1e-12 of `best`, so the outcome is exactly sklearn's.
#[inline(always)]
fn proxy_if_better(pl: f64, pr: f64, nl: usize, nr: usize, recip: &[f64], best: f64) -> Option<f64> {
    let estimate = pl * recip[nl] + pr * recip[nr];
    if estimate < best * (1.0 - 1e-12) {
        return None;
    }
    let proxy = pl / nl as f64 + pr / nr as f64;
    (proxy > best).then_some(proxy)
}

/// sklearn's threshold between consecutive distinct sorted values `a < b`.
#[inline]
fn midpoint_threshold(a: f32, b: f32) -> f64 {
    let (a, b) = (f64::from(a), f64::from(b));
    let t = a / 2.0 + b / 2.0;
    if t == b || t.is_infinite() { a } else { t }
}

/// Evaluates every split of one feature of a node (the inner loop of
/// `BestSplitter.node_split`, with `MSE.update` and `proxy_impurity_improvement`) for
/// `K` outputs. Returns the best `(position, threshold)` if it beats `best_proxy`, which it
/// updates.
#[inline]
fn scan<const K: usize>(input: &ScanInput<'_>, best_proxy: &mut f64) -> Option<(usize, f64)> {
    let ScanInput {
        xs,
        idx,
        y,
        sum_total,
        min_samples_leaf: msl,
        recip,
    } = *input;
    debug_assert_eq!(sum_total.len(), K);
    let m = xs.len();
    let mut total = [0.0; K];
    total.copy_from_slice(&sum_total[..K]);
    let mut left = [0.0; K];
    let mut cur = 0;
    let mut found = None;
    let mut p = 0;
    while p < m {
        while p + 1 < m && xs[p + 1] <= xs[p] + FEATURE_THRESHOLD {
            p += 1;
        }
        p += 1;
        if p >= m {
            break;
        }
        if p < msl || m - p < msl {
            continue;
        }
        if p - cur <= m - p {
            for &s in &idx[cur..p] {
                let row = &y[s as usize * K..][..K];
                for k in 0..K {
                    left[k] += row[k];
                }
            }
        } else {
            left = total;
            for &s in idx[p..].iter().rev() {
                let row = &y[s as usize * K..][..K];
                for k in 0..K {
                    left[k] -= row[k];
                }
            }
        }
        cur = p;
        let (mut pl, mut pr) = (0.0, 0.0);
        for k in 0..K {
            let r = total[k] - left[k];
            pl += left[k] * left[k];
            pr += r * r;
        }
        if let Some(proxy) = proxy_if_better(pl, pr, p, m - p, recip, *best_proxy) {
            *best_proxy = proxy;
            found = Some((p, midpoint_threshold(xs[p - 1], xs[p])));
        }
    }
    found
}

/// [`scan`] for any number of outputs.
fn scan_dyn(input: &ScanInput<'_>, left: &mut [f64], best_proxy: &mut f64) -> Option<(usize, f64)> {
    let ScanInput {
        xs,
        idx,
        y,
        sum_total: total,
        min_samples_leaf: msl,
        recip,
    } = *input;
    let no = total.len();
    let m = xs.len();
    let left = &mut left[..no];
    left.fill(0.0);
    let mut cur = 0;
    let mut found = None;
    let mut p = 0;
    while p < m {
        while p + 1 < m && xs[p + 1] <= xs[p] + FEATURE_THRESHOLD {
            p += 1;
        }
        p += 1;
        if p >= m {
            break;
        }
        if p < msl || m - p < msl {
            continue;
        }
        if p - cur <= m - p {
            for &s in &idx[cur..p] {
                for (l, &v) in left.iter_mut().zip(&y[s as usize * no..][..no]) {
                    *l += v;
                }
            }
        } else {
            left.copy_from_slice(total);
            for &s in idx[p..].iter().rev() {
                for (l, &v) in left.iter_mut().zip(&y[s as usize * no..][..no]) {
                    *l -= v;
                }
            }
        }
        cur = p;
        let (mut pl, mut pr) = (0.0, 0.0);
        for (&l, &t) in left.iter().zip(total) {
            let r = t - l;
            pl += l * l;
            pr += r * r;
        }
        if let Some(proxy) = proxy_if_better(pl, pr, p, m - p, recip, *best_proxy) {
            *best_proxy = proxy;
            found = Some((p, midpoint_threshold(xs[p - 1], xs[p])));
        }
    }
    found
}
