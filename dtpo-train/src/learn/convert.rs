//! A fitted regression tree (sklearn's creation order) into a dtpo-core preorder tree.

use crate::learn::cart::{CartNode, RegressionTree};
use dtpo_core::tree::{LeafKind, Node, OwnedTree, TreeError};

/// Converts `reg` into a preorder [`OwnedTree`], mapping each leaf's fitted value through
/// `leaf_params` (which must return `kind.stride()` values). Also returns the training samples
/// that reached each preorder node.
pub fn to_tree(
    reg: &RegressionTree,
    obs_dim: usize,
    kind: LeafKind,
    leaf_params: impl Fn(&[f64]) -> Vec<f32>,
) -> Result<(OwnedTree, Vec<u64>), TreeError> {
    let n = reg.nodes.len();
    let mut order = Vec::with_capacity(n);
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        order.push(i);
        if let Some(CartNode::Split { left, right, .. }) = reg.nodes.get(i) {
            stack.push(*right);
            stack.push(*left);
        }
    }
    let mut new_index = vec![0u32; n];
    for (pos, old) in order.iter().enumerate() {
        new_index[*old] = pos as u32;
    }
    let mut nodes = Vec::with_capacity(order.len());
    let mut params = Vec::new();
    let mut samples = Vec::with_capacity(order.len());
    let mut leaves = 0u32;
    for old in &order {
        let node = &reg.nodes[*old];
        samples.push(node.n_samples() as u64);
        match node {
            CartNode::Split {
                feature,
                threshold,
                left,
                right,
                ..
            } => nodes.push(Node::Split {
                feature: *feature as u32,
                threshold: *threshold,
                left: new_index[*left],
                right: new_index[*right],
            }),
            CartNode::Leaf { value, .. } => {
                nodes.push(Node::Leaf { leaf: leaves });
                params.extend(leaf_params(value));
                leaves += 1;
            }
        }
    }
    Ok((OwnedTree::new(obs_dim, kind, nodes, params)?, samples))
}
