//! The decision-tree policy: nodes, validated construction and inference.
//!
//! A [`TreePolicy`] is stored in **preorder**: node 0 is the root, a split at `i` has its left child
//! at `i + 1` and its right child after the whole left subtree, and leaves are numbered `0, 1, …` in
//! node order. Construction checks all of it, so that every `TreePolicy` is a tree: inference
//! terminates within [`MAX_DEPTH`] comparisons, reads only valid indices, allocates nothing and
//! never panics. `tree.json` files may use any child order the format allows; the reader renumbers.
//!
//! The decision at a split is `obs[feature] <= threshold` in `f32`; NaN compares false and goes
//! right. Nothing else in the project decides.

use serde::{Deserialize, Serialize};

/// Most nodes a tree may have (the tree.json reader's limit).
pub const MAX_NODES: usize = 1_000_000;
/// Deepest a leaf may lie (the root has depth 0).
pub const MAX_DEPTH: usize = 512;

/// One node of a tree.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Node {
    /// `obs[feature] <= threshold` goes to `left`, anything else (NaN included) to `right`.
    Split {
        /// Observation index.
        feature: u32,
        /// Finite `f32` threshold.
        threshold: f32,
        /// Left child (always the next node in preorder).
        left: u32,
        /// Right child.
        right: u32,
    },
    /// A leaf; `leaf` indexes the leaf table (leaves are numbered in node order).
    Leaf {
        /// Leaf number.
        leaf: u32,
    },
}

impl Node {
    /// A split: `obs[feature] <= threshold` goes to `left`, anything else to `right`.
    pub const fn split(feature: u32, threshold: f32, left: u32, right: u32) -> Node {
        Node::Split {
            feature,
            threshold,
            left,
            right,
        }
    }

    /// The leaf with number `leaf`.
    pub const fn leaf(leaf: u32) -> Node {
        Node::Leaf { leaf }
    }
}

/// What a leaf holds: the kind and number of actions a tree chooses from (the plant's
/// [`ActionSpace`](crate::env::ActionSpace) has bounds too; this has only sizes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LeafKind {
    /// A diagonal Gaussian over `dim` continuous action dimensions: per leaf `dim` means then
    /// `dim` standard deviations.
    Continuous {
        /// Action dimensions.
        dim: u32,
    },
    /// A categorical distribution over `n_actions`: per leaf `n_actions` probabilities.
    Discrete {
        /// Number of actions.
        n_actions: u32,
    },
}

impl LeafKind {
    /// Parameters stored per leaf.
    pub fn stride(self) -> usize {
        match self {
            LeafKind::Continuous { dim } => 2 * dim as usize,
            LeafKind::Discrete { n_actions } => n_actions as usize,
        }
    }
}

/// The parameters of one leaf.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Leaf<'a> {
    /// Gaussian leaf; the deterministic policy is `mean`.
    Continuous {
        /// Per-dimension mean.
        mean: &'a [f32],
        /// Per-dimension standard deviation (> 0).
        std: &'a [f32],
    },
    /// Categorical leaf; the deterministic policy is `action`.
    Discrete {
        /// The argmax of `probs`, lowest index on ties.
        action: usize,
        /// Action probabilities.
        probs: &'a [f32],
    },
}

/// Why a tree could not be built. Node numbers are preorder positions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TreeError {
    /// No nodes.
    Empty,
    /// More than [`MAX_NODES`] nodes.
    TooManyNodes(usize),
    /// Zero observation or action dimensions.
    ZeroDimension,
    /// A split reads an observation index that does not exist.
    FeatureOutOfRange {
        /// The node.
        node: usize,
        /// Its feature.
        feature: u32,
    },
    /// A split's threshold is NaN or infinite.
    NonFiniteThreshold {
        /// The node.
        node: usize,
    },
    /// A split's children are not where preorder puts them (left must be `node + 1`, right after it).
    BadChildren {
        /// The node.
        node: usize,
    },
    /// The node is not where a preorder walk from the root arrives next.
    NotPreorder {
        /// The node.
        node: usize,
    },
    /// A leaf lies deeper than [`MAX_DEPTH`].
    TooDeep {
        /// The node.
        node: usize,
    },
    /// Leaves must be numbered `0, 1, …` in node order.
    LeafOutOfOrder {
        /// The node.
        node: usize,
        /// The number it should have.
        expected: usize,
    },
    /// The parameter table does not hold `stride` values for every leaf.
    ParamsLength {
        /// Values needed.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// A leaf parameter is NaN or infinite.
    NonFiniteLeaf {
        /// The node.
        node: usize,
    },
    /// A standard deviation is not positive.
    NonPositiveStd {
        /// The node.
        node: usize,
    },
    /// A probability is outside `[0, 1]`.
    BadProbability {
        /// The node.
        node: usize,
    },
}

impl core::fmt::Display for TreeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            TreeError::Empty => f.write_str("the tree has no nodes"),
            TreeError::TooManyNodes(n) => write!(f, "{n} nodes is more than the limit of {MAX_NODES}"),
            TreeError::ZeroDimension => f.write_str("observation and action dimensions must be at least 1"),
            TreeError::FeatureOutOfRange { node, feature } => {
                write!(f, "node {node}: feature {feature} is out of range")
            }
            TreeError::NonFiniteThreshold { node } => write!(f, "node {node}: threshold is not finite"),
            TreeError::BadChildren { node } => write!(f, "node {node}: children are not in preorder"),
            TreeError::NotPreorder { node } => write!(f, "node {node}: not reached in preorder"),
            TreeError::TooDeep { node } => write!(f, "node {node}: deeper than {MAX_DEPTH}"),
            TreeError::LeafOutOfOrder { node, expected } => {
                write!(f, "node {node}: leaf should be numbered {expected}")
            }
            TreeError::ParamsLength { expected, found } => {
                write!(f, "leaf table has {found} values, expected {expected}")
            }
            TreeError::NonFiniteLeaf { node } => write!(f, "node {node}: leaf value is not finite"),
            TreeError::NonPositiveStd { node } => write!(f, "node {node}: std must be > 0"),
            TreeError::BadProbability { node } => write!(f, "node {node}: probability outside [0, 1]"),
        }
    }
}

impl core::error::Error for TreeError {}

/// Why an inference call could not answer. A validated tree never fails otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferenceError {
    /// The observation has the wrong length.
    ObservationLength {
        /// The tree's observation dimensions.
        expected: usize,
        /// The slice's length.
        found: usize,
    },
    /// A continuous-only call on a discrete tree, or the reverse.
    WrongActionKind,
}

impl core::fmt::Display for InferenceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            InferenceError::ObservationLength { expected, found } => {
                write!(f, "observation has {found} values, the tree reads {expected}")
            }
            InferenceError::WrongActionKind => f.write_str("wrong action kind for this tree"),
        }
    }
}

impl core::error::Error for InferenceError {}

/// A validated decision-tree policy over node storage `N` and leaf-parameter storage `P`
/// (slices, arrays, `heapless::Vec`, or `Vec` with `alloc`).
#[derive(Clone, Debug, PartialEq)]
pub struct TreePolicy<N, P> {
    obs_dim: usize,
    kind: LeafKind,
    nodes: N,
    params: P,
    n_leaves: usize,
    depth: usize,
}

/// A tree borrowing its storage.
pub type TreeRef<'a> = TreePolicy<&'a [Node], &'a [f32]>;
/// A tree owning its storage.
#[cfg(feature = "alloc")]
pub type OwnedTree = TreePolicy<alloc::vec::Vec<Node>, alloc::vec::Vec<f32>>;

// Pack a pending node index and its depth into one u32 (node < 2^21, depth < 2^11), so that the
// validation stack for MAX_DEPTH fits in 2 KiB without an allocator.
const NODE_BITS: u32 = 21;
const _: () = assert!(MAX_NODES < (1 << NODE_BITS) && MAX_DEPTH < (1 << (32 - NODE_BITS)));

impl<N: AsRef<[Node]>, P: AsRef<[f32]>> TreePolicy<N, P> {
    /// Validates and wraps a preorder tree (see the module docs for the rules).
    pub fn new(obs_dim: usize, kind: LeafKind, nodes: N, params: P) -> Result<Self, TreeError> {
        let (n_leaves, depth) = validate(obs_dim, kind, nodes.as_ref(), params.as_ref())?;
        Ok(TreePolicy {
            obs_dim,
            kind,
            nodes,
            params,
            n_leaves,
            depth,
        })
    }

    /// Observation dimensions read by the tree.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// What the leaves hold.
    pub fn kind(&self) -> LeafKind {
        self.kind
    }

    /// The nodes in preorder.
    pub fn nodes(&self) -> &[Node] {
        self.nodes.as_ref()
    }

    /// The leaf table (`kind().stride()` values per leaf).
    pub fn params(&self) -> &[f32] {
        self.params.as_ref()
    }

    /// Number of leaves.
    pub fn n_leaves(&self) -> usize {
        self.n_leaves
    }

    /// Depth of the deepest leaf (a single leaf has depth 0).
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Gives the storage back.
    pub fn into_parts(self) -> (usize, LeafKind, N, P) {
        (self.obs_dim, self.kind, self.nodes, self.params)
    }

    /// A borrowed view of this tree.
    pub fn as_ref(&self) -> TreeRef<'_> {
        TreePolicy {
            obs_dim: self.obs_dim,
            kind: self.kind,
            nodes: self.nodes.as_ref(),
            params: self.params.as_ref(),
            n_leaves: self.n_leaves,
            depth: self.depth,
        }
    }

    fn check_obs(&self, len: usize) -> Result<(), InferenceError> {
        if len == self.obs_dim {
            Ok(())
        } else {
            Err(InferenceError::ObservationLength {
                expected: self.obs_dim,
                found: len,
            })
        }
    }

    /// The number of the leaf `obs` falls into.
    #[inline]
    pub fn leaf_id(&self, obs: &[f32]) -> Result<usize, InferenceError> {
        self.check_obs(obs.len())?;
        Ok(self.walk(|feature, threshold| match obs.get(feature) {
            Some(x) => *x <= threshold,
            None => false,
        }))
    }

    /// Walks from the root; `goes_left(feature, threshold)` decides each split. Bounded by
    /// [`MAX_DEPTH`] steps and index-checked, so even a corrupted tree cannot hang or panic.
    #[inline]
    pub(crate) fn walk(&self, mut goes_left: impl FnMut(usize, f32) -> bool) -> usize {
        let nodes = self.nodes.as_ref();
        let mut i = 0usize;
        for _ in 0..=MAX_DEPTH {
            match nodes.get(i) {
                Some(Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                }) => {
                    i = if goes_left(*feature as usize, *threshold) {
                        *left
                    } else {
                        *right
                    } as usize;
                }
                Some(Node::Leaf { leaf }) => return *leaf as usize,
                None => break,
            }
        }
        0
    }

    /// The parameters of leaf number `id`.
    pub fn leaf_by_id(&self, id: usize) -> Option<Leaf<'_>> {
        let stride = self.kind.stride();
        let row = self
            .params
            .as_ref()
            .get(id.checked_mul(stride)?..id.checked_add(1)?.checked_mul(stride)?)?;
        Some(match self.kind {
            LeafKind::Continuous { dim } => {
                let (mean, std) = row.split_at(dim as usize);
                Leaf::Continuous { mean, std }
            }
            LeafKind::Discrete { .. } => Leaf::Discrete {
                action: argmax(row),
                probs: row,
            },
        })
    }

    /// The leaf `obs` falls into.
    pub fn leaf(&self, obs: &[f32]) -> Result<Leaf<'_>, InferenceError> {
        let id = self.leaf_id(obs)?;
        // A validated tree has every leaf id in its table.
        self.leaf_by_id(id).ok_or(InferenceError::WrongActionKind)
    }

    /// The deterministic continuous action: the leaf mean (no copy).
    #[inline]
    pub fn mean(&self, obs: &[f32]) -> Result<&[f32], InferenceError> {
        match self.leaf(obs)? {
            Leaf::Continuous { mean, .. } => Ok(mean),
            Leaf::Discrete { .. } => Err(InferenceError::WrongActionKind),
        }
    }

    /// The deterministic discrete action: the leaf's argmax.
    #[inline]
    pub fn action_index(&self, obs: &[f32]) -> Result<usize, InferenceError> {
        match self.leaf(obs)? {
            Leaf::Discrete { action, .. } => Ok(action),
            Leaf::Continuous { .. } => Err(InferenceError::WrongActionKind),
        }
    }

    /// The preorder index of the node holding leaf number `id`.
    pub fn node_of_leaf(&self, id: usize) -> Option<usize> {
        self.nodes
            .as_ref()
            .iter()
            .position(|n| matches!(n, Node::Leaf { leaf } if *leaf as usize == id))
    }
}

/// Index of the largest value, lowest index on ties (NaN never wins).
pub fn argmax(values: &[f32]) -> usize {
    let mut best: Option<(usize, f32)> = None;
    for (i, v) in values.iter().enumerate() {
        match best {
            _ if v.is_nan() => {}
            Some((_, b)) if *v <= b => {}
            _ => best = Some((i, *v)),
        }
    }
    best.map_or(0, |(i, _)| i)
}

fn validate(obs_dim: usize, kind: LeafKind, nodes: &[Node], params: &[f32]) -> Result<(usize, usize), TreeError> {
    let n = nodes.len();
    if n == 0 {
        return Err(TreeError::Empty);
    }
    if n > MAX_NODES {
        return Err(TreeError::TooManyNodes(n));
    }
    let stride = kind.stride();
    if obs_dim == 0 || stride == 0 || obs_dim > u32::MAX as usize {
        return Err(TreeError::ZeroDimension);
    }
    let mut stack = [0u32; MAX_DEPTH + 1];
    let mut sp = 0usize;
    let mut n_leaves = 0usize;
    let mut max_depth = 0usize;
    let mut depth = 0usize;
    let mut prev_was_split = false;
    for (i, node) in nodes.iter().enumerate() {
        if i > 0 {
            if prev_was_split {
                depth += 1;
            } else {
                let Some(top) = sp.checked_sub(1) else {
                    return Err(TreeError::NotPreorder { node: i });
                };
                sp = top;
                let packed = stack.get(top).copied().unwrap_or(0);
                if (packed & ((1 << NODE_BITS) - 1)) as usize != i {
                    return Err(TreeError::NotPreorder { node: i });
                }
                depth = (packed >> NODE_BITS) as usize;
            }
        }
        if depth > MAX_DEPTH {
            return Err(TreeError::TooDeep { node: i });
        }
        max_depth = max_depth.max(depth);
        match *node {
            Node::Split {
                feature,
                threshold,
                left,
                right,
            } => {
                if feature as usize >= obs_dim {
                    return Err(TreeError::FeatureOutOfRange { node: i, feature });
                }
                if !threshold.is_finite() {
                    return Err(TreeError::NonFiniteThreshold { node: i });
                }
                let (left, right) = (left as usize, right as usize);
                if left != i + 1 || right <= left || right >= n {
                    return Err(TreeError::BadChildren { node: i });
                }
                if depth + 1 > MAX_DEPTH {
                    return Err(TreeError::TooDeep { node: i + 1 });
                }
                let slot = stack.get_mut(sp).ok_or(TreeError::TooDeep { node: i })?;
                *slot = right as u32 | (((depth + 1) as u32) << NODE_BITS);
                sp += 1;
                prev_was_split = true;
            }
            Node::Leaf { leaf } => {
                if leaf as usize != n_leaves {
                    return Err(TreeError::LeafOutOfOrder {
                        node: i,
                        expected: n_leaves,
                    });
                }
                let row = params
                    .get(n_leaves * stride..(n_leaves + 1) * stride)
                    .ok_or(TreeError::ParamsLength {
                        expected: (n_leaves + 1) * stride,
                        found: params.len(),
                    })?;
                check_leaf(i, kind, row)?;
                n_leaves += 1;
                prev_was_split = false;
            }
        }
    }
    if prev_was_split {
        return Err(TreeError::BadChildren { node: n - 1 });
    }
    if let Some(top) = sp.checked_sub(1) {
        let packed = stack.get(top).copied().unwrap_or(0);
        return Err(TreeError::NotPreorder {
            node: (packed & ((1 << NODE_BITS) - 1)) as usize,
        });
    }
    if params.len() != n_leaves * stride {
        return Err(TreeError::ParamsLength {
            expected: n_leaves * stride,
            found: params.len(),
        });
    }
    Ok((n_leaves, max_depth))
}

fn check_leaf(node: usize, kind: LeafKind, row: &[f32]) -> Result<(), TreeError> {
    if row.iter().any(|v| !v.is_finite()) {
        return Err(TreeError::NonFiniteLeaf { node });
    }
    match kind {
        LeafKind::Continuous { dim } => {
            if row.iter().skip(dim as usize).any(|s| *s <= 0.0) {
                return Err(TreeError::NonPositiveStd { node });
            }
        }
        LeafKind::Discrete { .. } => {
            if row.iter().any(|p| !(0.0..=1.0).contains(p)) {
                return Err(TreeError::BadProbability { node });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const C1: LeafKind = LeafKind::Continuous { dim: 1 };

    const fn split(feature: u32, threshold: f32, left: u32, right: u32) -> Node {
        Node::split(feature, threshold, left, right)
    }
    const fn leaf(leaf: u32) -> Node {
        Node::leaf(leaf)
    }

    fn small() -> ([Node; 5], [f32; 6]) {
        // root: x2 <= 0.5 ? (x0 <= -1 ? L0 : L1) : L2
        (
            [split(2, 0.5, 1, 4), split(0, -1.0, 2, 3), leaf(0), leaf(1), leaf(2)],
            [-2.0, 0.1, 0.0, 0.2, 2.0, 0.3],
        )
    }

    #[test]
    fn decisions_follow_le_left_and_nan_right() {
        let (n, p) = small();
        let t = TreePolicy::new(3, C1, &n[..], &p[..]).unwrap();
        assert_eq!(t.n_leaves(), 3);
        assert_eq!(t.depth(), 2);
        assert_eq!(t.leaf_id(&[-1.0, 0.0, 0.5]).unwrap(), 0);
        assert_eq!(
            t.leaf_id(&[f32::from_bits((-1.0f32).to_bits() - 1), 0.0, 0.5]).unwrap(),
            1
        );
        assert_eq!(t.leaf_id(&[0.0, 0.0, f32::NAN]).unwrap(), 2);
        assert_eq!(t.leaf_id(&[f32::NAN, 0.0, 0.0]).unwrap(), 1);
        assert_eq!(t.leaf_id(&[f32::NEG_INFINITY, 0.0, f32::NEG_INFINITY]).unwrap(), 0);
        assert_eq!(t.leaf_id(&[0.0, 0.0, f32::INFINITY]).unwrap(), 2);
        assert_eq!(t.mean(&[0.0, 0.0, 1.0]).unwrap(), &[2.0]);
        assert_eq!(
            t.leaf(&[-5.0, 0.0, 0.0]).unwrap(),
            Leaf::Continuous {
                mean: &[-2.0],
                std: &[0.1]
            }
        );
        assert_eq!(t.action_index(&[0.0; 3]), Err(InferenceError::WrongActionKind));
        assert_eq!(
            t.leaf_id(&[0.0; 2]),
            Err(InferenceError::ObservationLength { expected: 3, found: 2 })
        );
        assert_eq!(t.node_of_leaf(2), Some(4));
    }

    #[test]
    fn zero_signs_compare_equal() {
        let n = [split(0, 0.0, 1, 2), leaf(0), leaf(1)];
        let p = [0.0, 1.0, 1.0, 1.0];
        let t = TreePolicy::new(1, C1, &n[..], &p[..]).unwrap();
        assert_eq!(t.leaf_id(&[-0.0]).unwrap(), 0);
        assert_eq!(t.leaf_id(&[0.0]).unwrap(), 0);
        assert_eq!(t.leaf_id(&[f32::from_bits(1)]).unwrap(), 1);
    }

    #[test]
    fn discrete_leaves_pick_the_lowest_argmax() {
        let n = [split(0, 0.0, 1, 2), leaf(0), leaf(1)];
        let p = [0.4, 0.4, 0.2, 0.1, 0.2, 0.7];
        let t = TreePolicy::new(1, LeafKind::Discrete { n_actions: 3 }, &n[..], &p[..]).unwrap();
        assert_eq!(t.action_index(&[-1.0]).unwrap(), 0);
        assert_eq!(t.action_index(&[1.0]).unwrap(), 2);
        assert_eq!(argmax(&[f32::NAN, 1.0]), 1);
    }

    #[test]
    fn every_structural_rule_is_checked() {
        let (n, p) = small();
        let check = |nodes: &[Node], params: &[f32]| TreePolicy::new(3, C1, nodes, params).map(|_| ());
        assert_eq!(check(&[], &[]), Err(TreeError::Empty));
        assert_eq!(
            TreePolicy::new(0, C1, &n[..], &p[..]).map(|_| ()),
            Err(TreeError::ZeroDimension)
        );
        let mut m = n;
        m[1] = split(3, 0.0, 2, 3);
        assert_eq!(check(&m, &p), Err(TreeError::FeatureOutOfRange { node: 1, feature: 3 }));
        m = n;
        m[1] = split(0, f32::NAN, 2, 3);
        assert_eq!(check(&m, &p), Err(TreeError::NonFiniteThreshold { node: 1 }));
        m = n;
        m[0] = split(2, 0.5, 2, 4);
        assert_eq!(check(&m, &p), Err(TreeError::BadChildren { node: 0 }));
        m = n;
        m[0] = split(2, 0.5, 1, 5);
        assert_eq!(check(&m, &p), Err(TreeError::BadChildren { node: 0 }));
        m = n;
        m[0] = split(2, 0.5, 1, 3); // right child inside the left subtree
        assert_eq!(check(&m, &p), Err(TreeError::NotPreorder { node: 4 }));
        m = n;
        m[3] = leaf(2);
        assert_eq!(check(&m, &p), Err(TreeError::LeafOutOfOrder { node: 3, expected: 1 }));
        assert_eq!(
            check(&n, &p[..4]),
            Err(TreeError::ParamsLength { expected: 6, found: 4 })
        );
        let mut long = [0.0f32; 8];
        long[..6].copy_from_slice(&p);
        long[7] = 1.0;
        assert_eq!(check(&n, &long), Err(TreeError::ParamsLength { expected: 6, found: 8 }));
        let mut q = p;
        q[2] = f32::INFINITY;
        assert_eq!(check(&n, &q), Err(TreeError::NonFiniteLeaf { node: 3 }));
        q = p;
        q[3] = 0.0;
        assert_eq!(check(&n, &q), Err(TreeError::NonPositiveStd { node: 3 }));
        // a leaf after the tree is complete: unreachable
        let extra = [leaf(0), leaf(1)];
        assert_eq!(
            check(&extra, &[0.0, 1.0, 0.0, 1.0]),
            Err(TreeError::NotPreorder { node: 1 })
        );
        // split as last node
        assert_eq!(
            check(&[split(0, 0.0, 1, 2)], &[]),
            Err(TreeError::BadChildren { node: 0 })
        );
        let dq = [split(0, 0.0, 1, 2), leaf(0), leaf(1)];
        assert_eq!(
            TreePolicy::new(
                1,
                LeafKind::Discrete { n_actions: 2 },
                &dq[..],
                &[0.5, 0.5, 1.5, -0.5][..]
            )
            .map(|_| ()),
            Err(TreeError::BadProbability { node: 2 })
        );
    }

    #[test]
    fn depth_limit_is_an_error_not_a_crash() {
        extern crate alloc;
        use alloc::vec::Vec;
        // a left-leaning chain of depth d: split i has left i+1; right leaves come after.
        let chain = |d: usize| {
            let mut nodes = Vec::new();
            // preorder of a "right-comb": split, leaf(left), split, leaf, ..., leaf, leaf
            for k in 0..d {
                let i = nodes.len() as u32;
                nodes.push(split(0, k as f32, i + 1, i + 2));
                nodes.push(leaf(k as u32));
            }
            nodes.push(leaf(d as u32));
            let params: Vec<f32> = (0..=d).flat_map(|_| [0.0f32, 1.0]).collect();
            (nodes, params)
        };
        let (n, p) = chain(MAX_DEPTH);
        assert_eq!(TreePolicy::new(1, C1, &n[..], &p[..]).unwrap().depth(), MAX_DEPTH);
        let (n, p) = chain(MAX_DEPTH + 1);
        assert!(matches!(
            TreePolicy::new(1, C1, &n[..], &p[..]),
            Err(TreeError::TooDeep { .. })
        ));
    }
}
