//! The device side of dtpo: a controller that turns a measured pendulum state into a torque with
//! a decision-tree policy, using only `core` and `dtpo-core`.
#![no_std]

use dtpo_core::tree::{ActionKind, Node, TreeRef};

/// A hand-written energy-shaping tree (the seed policy until a trained one is generated):
/// push with the swing when hanging, brake near the top.
pub const SEED_NODES: [Node; 5] = [
    Node::Split {
        feature: 0,
        threshold: 0.0,
        left: 1,
        right: 2,
    },
    Node::Leaf { leaf: 0 },
    Node::Split {
        feature: 2,
        threshold: 0.0,
        left: 3,
        right: 4,
    },
    Node::Leaf { leaf: 1 },
    Node::Leaf { leaf: 2 },
];
/// Leaf means and stds of [`SEED_NODES`].
pub const SEED_PARAMS: [f32; 6] = [2.0, 0.1, -2.0, 0.1, 2.0, 0.1];

/// The seed tree as a validated policy, or `None` if the constants were edited into an invalid tree.
pub fn seed_policy() -> Option<TreeRef<'static>> {
    TreeRef::new(3, ActionKind::Continuous { dim: 1 }, &SEED_NODES[..], &SEED_PARAMS[..]).ok()
}
