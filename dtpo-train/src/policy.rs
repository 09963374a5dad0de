//! The policy being trained: a dtpo-core tree plus what its actions mean on the plant.

use crate::rng::TrainRng;
use dtpo_core::fixed::FixedPoint;
use dtpo_core::gaussian;
use dtpo_core::tree::{ActionKind, Leaf, Node, OwnedTree};
use rand_core::Rng;

/// A tree policy for Pendulum.
#[derive(Clone, Debug, PartialEq)]
pub enum Policy {
    /// DTPO-c: Gaussian leaves over the torque, clipped to `[low, high]` when sampled.
    Continuous {
        /// The tree (leaf table: mean, std).
        tree: OwnedTree,
        /// Torque bounds.
        low: f32,
        /// Torque bounds.
        high: f32,
    },
    /// DTPO: categorical leaves over a torque table.
    Discrete {
        /// The tree (leaf table: probabilities).
        tree: OwnedTree,
        /// Torque of each action.
        torques: Vec<f32>,
    },
}

/// What the tree sees: the observation itself, or its fixed-point quantization read back as `f32`.
pub fn tree_input(obs: [f32; 3], encoding: Option<FixedPoint>) -> [f32; 3] {
    match encoding {
        None => obs,
        Some(fp) => obs.map(|x| fp.dequantize(fp.quantize(x))),
    }
}

impl Policy {
    /// The reference's initial tree: one leaf with μ = 0, σ = 1 (DTPO-c) or uniform probabilities.
    pub fn initial_continuous(low: f32, high: f32) -> Self {
        let tree = OwnedTree::new(
            3,
            ActionKind::Continuous { dim: 1 },
            vec![Node::Leaf { leaf: 0 }],
            vec![0.0, 1.0],
        )
        .expect("a single leaf is a valid tree");
        Policy::Continuous { tree, low, high }
    }

    /// One leaf with uniform probabilities over `torques`.
    pub fn initial_discrete(torques: Vec<f32>) -> Self {
        let k = torques.len();
        let tree = OwnedTree::new(
            3,
            ActionKind::Discrete { n_actions: k as u32 },
            vec![Node::Leaf { leaf: 0 }],
            vec![1.0 / k as f32; k],
        )
        .expect("a single uniform leaf is a valid tree");
        Policy::Discrete { tree, torques }
    }

    /// The tree.
    pub fn tree(&self) -> &OwnedTree {
        match self {
            Policy::Continuous { tree, .. } | Policy::Discrete { tree, .. } => tree,
        }
    }

    /// The same action space with another tree.
    pub fn with_tree(&self, tree: OwnedTree) -> Self {
        match self {
            Policy::Continuous { low, high, .. } => Policy::Continuous {
                tree,
                low: *low,
                high: *high,
            },
            Policy::Discrete { torques, .. } => Policy::Discrete {
                tree,
                torques: torques.clone(),
            },
        }
    }

    /// Samples an action: returns what is stored in the batch (the clipped torque, or the action
    /// index as `f32`) and the torque to apply.
    pub fn sample(&self, x: &[f32; 3], rng: &mut TrainRng) -> (f32, f32) {
        match (self, self.tree().leaf(x)) {
            (Policy::Continuous { low, high, .. }, Ok(Leaf::Continuous { mean, std })) => {
                let mut a = [0.0f32];
                gaussian::sample_clipped(mean, std, &[*low], &[*high], rng, &mut a);
                (a[0], a[0])
            }
            (Policy::Discrete { torques, .. }, Ok(Leaf::Discrete { probs, .. })) => {
                let i = sample_categorical(probs, rng);
                (i as f32, torques.get(i).copied().unwrap_or(0.0))
            }
            _ => (0.0, 0.0),
        }
    }

    /// The deterministic torque: the leaf mean, or the argmax action's torque.
    pub fn deterministic_torque(&self, x: &[f32; 3]) -> f32 {
        match (self, self.tree().leaf(x)) {
            (Policy::Continuous { .. }, Ok(Leaf::Continuous { mean, .. })) => mean.first().copied().unwrap_or(0.0),
            (Policy::Discrete { torques, .. }, Ok(Leaf::Discrete { action, .. })) => {
                torques.get(action).copied().unwrap_or(0.0)
            }
            _ => 0.0,
        }
    }
}

/// Index drawn with probability `probs[i] / Σ probs`.
pub fn sample_categorical(probs: &[f32], rng: &mut TrainRng) -> usize {
    let total: f64 = probs.iter().map(|p| f64::from(*p)).sum();
    let u = ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) * total;
    let mut acc = 0.0;
    for (i, p) in probs.iter().enumerate() {
        acc += f64::from(*p);
        if u < acc {
            return i;
        }
    }
    probs.len().saturating_sub(1)
}
