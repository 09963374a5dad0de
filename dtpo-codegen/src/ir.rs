//! The decision structure one generated function implements: the tree with every split's test
//! fixed for one numeric type, splits whose outcome is known dropped, and equal sibling
//! subtrees merged.
//!
//! Built bottom-up over the preorder array (children always come after their parent, so a reverse
//! walk sees children first): no recursion, so a tree at the depth limit cannot overflow the
//! generator's stack. Every subtree gets a *shape* number by hash-consing (equal numbers ⟺
//! structurally equal subtrees with equal outputs), which makes the sibling test O(1).

use dtpo_core::tree::Node;
use std::collections::HashMap;
use std::hash::Hash;

/// What a split compares, in the generated function's number type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Test {
    /// `obs[f] <= t` in `f32` (NaN false).
    F32Le(f32),
    /// `obs[f] <= t` in `i32`.
    I32Le(i32),
    /// `obs[f] == i32::MIN`, the integer test `obs[f] <= i32::MIN` spelled so that no lint calls
    /// it absurd.
    I32EqMin,
}

impl Test {
    /// The threshold as a number that orders both kinds exactly.
    pub(crate) fn bound(self) -> f64 {
        match self {
            Test::F32Le(t) => f64::from(t),
            Test::I32Le(t) => f64::from(t),
            Test::I32EqMin => f64::from(i32::MIN),
        }
    }

    fn key(self) -> (u8, u64) {
        match self {
            Test::F32Le(t) => (0, u64::from(t.to_bits())),
            Test::I32Le(t) => (1, u64::from(t as u32)),
            Test::I32EqMin => (2, 0),
        }
    }
}

/// How a split decides for every input of the function's type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Decision {
    /// Always left: no comparison is emitted.
    Left,
    /// Always right: no comparison is emitted.
    Right,
    /// A real comparison.
    Test(Test),
}

/// One node of the structure.
#[derive(Clone, Debug)]
pub(crate) enum IrNode<L> {
    /// An output, and the tree nodes (preorder indices) whose outputs it stands for.
    Leaf { value: L, sources: Vec<usize> },
    /// `test(obs[feature])` goes left.
    Split {
        feature: usize,
        test: Test,
        /// The tree's `f32` threshold, for comments.
        threshold: f32,
        left: usize,
        right: usize,
    },
}

/// Each reachable node's decision (`None`: unreachable), top-down with what the path already
/// knows: after `x <= a` went left, `x <= b` with `b >= a` is always true; after it went right
/// (`x > a`, or NaN), `x <= b` with `b <= a` is always false. Both hold for NaN, so dropping such
/// splits changes no decision. Returns the decisions and the counts of splits decided by their
/// threshold alone and by the path.
fn path_decisions(
    nodes: &[Node],
    mut decide: impl FnMut(usize, f32) -> Decision,
) -> (Vec<Option<Decision>>, usize, usize) {
    enum Step {
        Visit(usize),
        /// Set the known upper (`hi`) or lower bound of a feature.
        Assign {
            feature: usize,
            hi: bool,
            value: Option<f64>,
        },
    }
    let obs_dim = nodes
        .iter()
        .filter_map(|n| match n {
            Node::Split { feature, .. } => Some(*feature as usize + 1),
            Node::Leaf { .. } => None,
        })
        .max()
        .unwrap_or(0);
    // x <= hi[f] and x > lo[f] hold on the current path (when Some).
    let (mut lo, mut hi) = (vec![None::<f64>; obs_dim], vec![None::<f64>; obs_dim]);
    let mut decisions = vec![None; nodes.len()];
    let (mut constant, mut redundant) = (0, 0);
    let mut stack = vec![Step::Visit(0)];
    while let Some(step) = stack.pop() {
        let i = match step {
            Step::Visit(i) => i,
            Step::Assign {
                feature,
                hi: true,
                value,
            } => {
                hi[feature] = value;
                continue;
            }
            Step::Assign {
                feature,
                hi: false,
                value,
            } => {
                lo[feature] = value;
                continue;
            }
        };
        match nodes.get(i) {
            None => {}
            Some(Node::Leaf { .. }) => decisions[i] = Some(Decision::Left),
            Some(&Node::Split {
                feature,
                threshold,
                left,
                right,
            }) => {
                let f = feature as usize;
                let decision = match decide(f, threshold) {
                    Decision::Test(test) => {
                        let b = test.bound();
                        if hi[f].is_some_and(|h| h <= b) {
                            redundant += 1;
                            Decision::Left
                        } else if lo[f].is_some_and(|l| l >= b) {
                            redundant += 1;
                            Decision::Right
                        } else {
                            Decision::Test(test)
                        }
                    }
                    fixed => {
                        constant += 1;
                        fixed
                    }
                };
                decisions[i] = Some(decision);
                match decision {
                    Decision::Left => stack.push(Step::Visit(left as usize)),
                    Decision::Right => stack.push(Step::Visit(right as usize)),
                    Decision::Test(test) => {
                        let b = Some(test.bound());
                        // Run in order: left with hi = b, restore hi, right with lo = b, restore lo.
                        stack.push(Step::Assign {
                            feature: f,
                            hi: false,
                            value: lo[f],
                        });
                        stack.push(Step::Visit(right as usize));
                        stack.push(Step::Assign {
                            feature: f,
                            hi: false,
                            value: b,
                        });
                        stack.push(Step::Assign {
                            feature: f,
                            hi: true,
                            value: hi[f],
                        });
                        stack.push(Step::Visit(left as usize));
                        stack.push(Step::Assign {
                            feature: f,
                            hi: true,
                            value: b,
                        });
                    }
                }
            }
        }
    }
    (decisions, constant, redundant)
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum ShapeKey<L> {
    Leaf(L),
    Split(usize, (u8, u64), u32, u32),
}

/// Counts for the header.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Stats {
    /// Comparisons emitted.
    pub comparisons: usize,
    /// Outputs emitted.
    pub leaves: usize,
    /// Splits dropped because they always go one way.
    pub constant_splits: usize,
    /// Splits dropped because an earlier split on the path already decides them.
    pub redundant_splits: usize,
    /// Splits dropped because both sides gave the same output.
    pub merged_splits: usize,
}

/// The structure of one function.
#[derive(Clone, Debug)]
pub(crate) struct Ir<L> {
    pub nodes: Vec<IrNode<L>>,
    shapes: Vec<u32>,
    pub root: usize,
    pub stats: Stats,
}

/// Builds a structure bottom-up, children before parents, with every subtree's shape interned.
pub(crate) struct Assembler<L> {
    ir: Ir<L>,
    interned: HashMap<ShapeKey<L>, u32>,
}

impl<L: Clone + Eq + Hash> Assembler<L> {
    pub fn new(capacity: usize) -> Self {
        Assembler {
            ir: Ir {
                nodes: Vec::with_capacity(capacity),
                shapes: Vec::with_capacity(capacity),
                root: 0,
                stats: Stats::default(),
            },
            interned: HashMap::new(),
        }
    }

    fn shape_of(&mut self, key: ShapeKey<L>) -> u32 {
        let next = self.interned.len() as u32;
        *self.interned.entry(key).or_insert(next)
    }

    /// An output standing for the tree nodes `sources`.
    pub fn leaf(&mut self, value: L, sources: Vec<usize>) -> usize {
        let shape = self.shape_of(ShapeKey::Leaf(value.clone()));
        self.ir.push(IrNode::Leaf { value, sources }, shape)
    }

    /// `test(obs[feature])` ? `left` : `right`; when both sides have the same shape, the left one
    /// (which then also stands for the right one's tree nodes) instead.
    pub fn split(&mut self, feature: usize, test: Test, threshold: f32, left: usize, right: usize) -> usize {
        if self.ir.shapes[left] == self.ir.shapes[right] {
            self.ir.stats.merged_splits += 1;
            self.ir.merge_into(left, right);
            return left;
        }
        let key = ShapeKey::Split(feature, test.key(), self.ir.shapes[left], self.ir.shapes[right]);
        let shape = self.shape_of(key);
        self.ir.push(
            IrNode::Split {
                feature,
                test,
                threshold,
                left,
                right,
            },
            shape,
        )
    }

    /// The structure rooted at `root`, its comparisons and outputs counted.
    pub fn finish(mut self, root: usize) -> Ir<L> {
        self.ir.root = root;
        self.ir.count();
        self.ir
    }
}

impl<L: Clone + Eq + Hash> Ir<L> {
    /// Builds the structure of `tree`: `leaf_value(leaf number)` is a leaf's output,
    /// `decide(feature, threshold)` a split's test.
    pub fn build(
        tree_nodes: &[Node],
        mut leaf_value: impl FnMut(usize) -> L,
        decide: impl FnMut(usize, f32) -> Decision,
    ) -> Self {
        let mut asm = Assembler::new(tree_nodes.len());
        let (decisions, constant, redundant) = path_decisions(tree_nodes, decide);
        // built[i]: the IR node standing for tree node i (filled in reverse preorder, reachable
        // nodes only).
        let mut built = vec![usize::MAX; tree_nodes.len()];
        for (i, node) in tree_nodes.iter().enumerate().rev() {
            let Some(decision) = decisions[i] else { continue };
            built[i] = match *node {
                Node::Leaf { leaf } => asm.leaf(leaf_value(leaf as usize), vec![i]),
                Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                } => {
                    let (left, right) = (left as usize, right as usize);
                    match decision {
                        Decision::Left => built[left],
                        Decision::Right => built[right],
                        Decision::Test(test) => asm.split(feature as usize, test, threshold, built[left], built[right]),
                    }
                }
            };
        }
        let mut ir = asm.finish(built.first().copied().unwrap_or(0));
        ir.stats.constant_splits = constant;
        ir.stats.redundant_splits = redundant;
        ir
    }
}

impl<L> Ir<L> {
    fn push(&mut self, node: IrNode<L>, shape: u32) -> usize {
        self.nodes.push(node);
        self.shapes.push(shape);
        self.nodes.len() - 1
    }

    /// Folds subtree `b` into the equal-shaped subtree `a`: `a`'s leaves also stand for `b`'s
    /// tree nodes. Each IR node has one parent, so `b` is simply abandoned.
    fn merge_into(&mut self, a: usize, b: usize) {
        let mut stack = vec![(a, b)];
        while let Some((a, b)) = stack.pop() {
            match (&self.nodes[a], &self.nodes[b]) {
                (IrNode::Leaf { .. }, IrNode::Leaf { sources, .. }) => {
                    let more = sources.clone();
                    if let IrNode::Leaf { sources, .. } = &mut self.nodes[a] {
                        sources.extend(more);
                    }
                }
                (
                    IrNode::Split {
                        left: al, right: ar, ..
                    },
                    IrNode::Split {
                        left: bl, right: br, ..
                    },
                ) => {
                    stack.push((*ar, *br));
                    stack.push((*al, *bl));
                }
                // Equal shapes have equal structure.
                _ => unreachable!("merging subtrees of different shapes"),
            }
        }
    }

    fn count(&mut self) {
        let (mut comparisons, mut leaves) = (0, 0);
        let mut stack = vec![self.root];
        while let Some(i) = stack.pop() {
            match &self.nodes[i] {
                IrNode::Leaf { .. } => leaves += 1,
                IrNode::Split { left, right, .. } => {
                    comparisons += 1;
                    stack.push(*right);
                    stack.push(*left);
                }
            }
        }
        self.stats.comparisons = comparisons;
        self.stats.leaves = leaves;
    }

    /// Whether some `if … else if … else` chain of the emitted code has two equal arms (clippy's
    /// `if_same_then_else` flags that, although the conditions differ and nothing can be merged).
    /// A chain is a split, its right child while that is a split, and the last right child.
    pub fn has_chain_with_equal_arms(&self) -> bool {
        let mut stack = vec![self.root];
        while let Some(start) = stack.pop() {
            let mut arms = Vec::new();
            let mut i = start;
            while let IrNode::Split { left, right, .. } = &self.nodes[i] {
                arms.push(self.shapes[*left]);
                stack.push(*left);
                i = *right;
            }
            if arms.is_empty() {
                continue;
            }
            arms.push(self.shapes[i]);
            let mut sorted = arms.clone();
            sorted.sort_unstable();
            sorted.dedup();
            if sorted.len() != arms.len() {
                return true;
            }
        }
        false
    }

    /// For each tree node (by preorder index), how many emitted leaves stand for it: 0 for
    /// internal nodes, 1 normally, more when a re-laid structure cuts one tree leaf's box into
    /// several places. Indices past the end count 0.
    pub fn leaf_places(&self) -> Vec<usize> {
        let mut places = Vec::new();
        let mut stack = vec![self.root];
        while let Some(i) = stack.pop() {
            match &self.nodes[i] {
                IrNode::Leaf { sources, .. } => {
                    for &s in sources {
                        if places.len() <= s {
                            places.resize(s + 1, 0);
                        }
                        places[s] += 1;
                    }
                }
                IrNode::Split { left, right, .. } => {
                    stack.push(*right);
                    stack.push(*left);
                }
            }
        }
        places
    }

    /// The features the emitted code compares, ascending.
    pub fn features(&self) -> Vec<usize> {
        let mut out = Vec::new();
        let mut stack = vec![self.root];
        while let Some(i) = stack.pop() {
            if let IrNode::Split {
                feature, left, right, ..
            } = &self.nodes[i]
            {
                out.push(*feature);
                stack.push(*right);
                stack.push(*left);
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Every test of the emitted code.
    pub fn tests(&self) -> Vec<Test> {
        let mut out = Vec::new();
        let mut stack = vec![self.root];
        while let Some(i) = stack.pop() {
            if let IrNode::Split { test, left, right, .. } = &self.nodes[i] {
                out.push(*test);
                stack.push(*right);
                stack.push(*left);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dtpo_core::tree::{LeafKind, TreePolicy};

    const fn split(feature: u32, threshold: f32, left: u32, right: u32) -> Node {
        Node::split(feature, threshold, left, right)
    }

    #[test]
    fn equal_siblings_merge_recursively_and_constant_splits_vanish() {
        // 0: x0 <= 0 ? (1: x1 <= 1 ? A : B) : (4: x1 <= 1 ? A : B) -> one split on x1.
        let nodes = [
            split(0, 0.0, 1, 4),
            split(1, 1.0, 2, 3),
            Node::Leaf { leaf: 0 },
            Node::Leaf { leaf: 1 },
            split(1, 1.0, 5, 6),
            Node::Leaf { leaf: 2 },
            Node::Leaf { leaf: 3 },
        ];
        let values = [1.0f32, 2.0, 1.0, 2.0];
        let params: Vec<f32> = values.iter().flat_map(|v| [*v, 1.0]).collect();
        let tree = TreePolicy::new(2, LeafKind::Continuous { dim: 1 }, &nodes[..], &params[..]).unwrap();
        let ir = Ir::build(
            tree.nodes(),
            |l| values[l].to_bits(),
            |_, t| Decision::Test(Test::F32Le(t)),
        );
        assert_eq!(ir.stats.comparisons, 1);
        assert_eq!(ir.stats.leaves, 2);
        assert_eq!(ir.stats.merged_splits, 1);
        let IrNode::Split { left, .. } = &ir.nodes[ir.root] else {
            panic!()
        };
        let IrNode::Leaf { sources, .. } = &ir.nodes[*left] else {
            panic!()
        };
        assert_eq!(sources, &[2, 5]);

        // The root always right: only node 4's subtree remains.
        let ir = Ir::build(
            tree.nodes(),
            |l| values[l].to_bits(),
            |f, t| {
                if f == 0 {
                    Decision::Right
                } else {
                    Decision::Test(Test::F32Le(t))
                }
            },
        );
        assert_eq!((ir.stats.comparisons, ir.stats.constant_splits), (1, 1));
        // x0 <= 1 ? (x0 <= 2 ? A : B) : (x0 <= 0.5 ? A : B): both inner splits are decided by the root.
        let nodes = [
            split(0, 1.0, 1, 4),
            split(0, 2.0, 2, 3),
            Node::Leaf { leaf: 0 },
            Node::Leaf { leaf: 1 },
            split(0, 0.5, 5, 6),
            Node::Leaf { leaf: 2 },
            Node::Leaf { leaf: 3 },
        ];
        let values = [1.0f32, 2.0, 3.0, 4.0];
        let redundant = TreePolicy::new(1, LeafKind::Continuous { dim: 1 }, &nodes[..], &params[..]).unwrap();
        let ir = Ir::build(
            redundant.nodes(),
            |l| values[l].to_bits(),
            |_, t| Decision::Test(Test::F32Le(t)),
        );
        assert_eq!(
            (ir.stats.comparisons, ir.stats.redundant_splits, ir.stats.leaves),
            (1, 2, 2)
        );
        let IrNode::Split { left, right, .. } = &ir.nodes[ir.root] else {
            panic!()
        };
        assert!(matches!(&ir.nodes[*left], IrNode::Leaf { sources, .. } if sources == &[2]));
        assert!(matches!(&ir.nodes[*right], IrNode::Leaf { sources, .. } if sources == &[6]));
        // -0.0 and 0.0 leaves are different outputs.
        let ir = Ir::build(
            tree.nodes(),
            |l| if l == 0 { 0.0f32 } else { -0.0f32 }.to_bits(),
            |_, t| Decision::Test(Test::F32Le(t)),
        );
        assert_eq!(ir.stats.leaves, 3);
    }

    #[test]
    fn leaf_places_count_every_emitted_copy_of_a_tree_leaf() {
        // x0 <= 0 ? A(node 1) : (x1 <= 0 ? B(node 2) : A(node 1) again), as a re-laid tree can be.
        let mut asm = Assembler::new(5);
        let a = asm.leaf(1u32, vec![1]);
        let b = asm.leaf(2u32, vec![2]);
        let a_again = asm.leaf(1u32, vec![1]);
        let inner = asm.split(1, Test::F32Le(0.0), 0.0, b, a_again);
        let root = asm.split(0, Test::F32Le(0.0), 0.0, a, inner);
        let ir = asm.finish(root);
        assert_eq!(ir.leaf_places(), vec![0, 2, 1]);
    }
}
