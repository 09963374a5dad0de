//! The policy being trained: a dtpo-core tree plus what its actions mean on the plant.

use crate::rng::TrainRng;
use dtpo_core::fixed::FixedPoint;
use dtpo_core::gaussian;
use dtpo_core::tree::{Leaf, LeafKind, Node, OwnedTree};
use rand_core::Rng;

/// A tree policy.
#[derive(Clone, Debug, PartialEq)]
pub enum Policy {
    /// DTPO-c: a diagonal Gaussian per leaf, one (μ, σ) per action dimension, each sample
    /// clipped to `[low, high]` of its dimension.
    Continuous {
        /// The tree (leaf table: means, then stds).
        tree: OwnedTree,
        /// Lower action bounds, one per dimension.
        low: Vec<f32>,
        /// Upper action bounds.
        high: Vec<f32>,
    },
    /// DTPO: categorical leaves over a table of commands (for a discretized plant, e.g. K
    /// torques; for a natively discrete plant, `[i as f32]` for action `i`).
    Discrete {
        /// The tree (leaf table: probabilities).
        tree: OwnedTree,
        /// The values sent to the plant for each action, all of the plant's action size.
        commands: Vec<Vec<f32>>,
    },
}

/// What the tree sees: the observation itself, or its fixed-point quantization read back as `f32`.
pub fn tree_input(obs: &mut [f32], encoding: Option<FixedPoint>) {
    if let Some(fp) = encoding {
        for x in obs {
            *x = fp.dequantize(fp.quantize(*x));
        }
    }
}

impl Policy {
    /// The reference's initial tree: one leaf with μ = 0 and σ = 1 in every dimension.
    pub fn initial_continuous(obs_dim: usize, low: Vec<f32>, high: Vec<f32>) -> Self {
        let dim = low.len();
        let mut params = vec![0.0; dim];
        params.extend(std::iter::repeat_n(1.0, dim));
        let tree = OwnedTree::new(
            obs_dim,
            LeafKind::Continuous { dim: dim as u32 },
            vec![Node::Leaf { leaf: 0 }],
            params,
        )
        .expect("a single leaf is a valid tree");
        Policy::Continuous { tree, low, high }
    }

    /// One leaf with uniform probabilities over `commands`.
    pub fn initial_discrete(obs_dim: usize, commands: Vec<Vec<f32>>) -> Self {
        let k = commands.len();
        let tree = OwnedTree::new(
            obs_dim,
            LeafKind::Discrete { n_actions: k as u32 },
            vec![Node::Leaf { leaf: 0 }],
            vec![1.0 / k as f32; k],
        )
        .expect("a single uniform leaf is a valid tree");
        Policy::Discrete { tree, commands }
    }

    /// The tree.
    pub fn tree(&self) -> &OwnedTree {
        match self {
            Policy::Continuous { tree, .. } | Policy::Discrete { tree, .. } => tree,
        }
    }

    /// Values per action sent to the plant.
    pub fn action_dim(&self) -> usize {
        match self {
            Policy::Continuous { low, .. } => low.len(),
            Policy::Discrete { commands, .. } => commands.first().map_or(1, Vec::len),
        }
    }

    /// Values per sample a rollout batch stores: the clipped action vector (DTPO-c) or the index.
    pub fn stored_dim(&self) -> usize {
        match self {
            Policy::Continuous { low, .. } => low.len(),
            Policy::Discrete { .. } => 1,
        }
    }

    /// The same action space with another tree.
    pub fn with_tree(&self, tree: OwnedTree) -> Self {
        match self {
            Policy::Continuous { low, high, .. } => Policy::Continuous {
                tree,
                low: low.clone(),
                high: high.clone(),
            },
            Policy::Discrete { commands, .. } => Policy::Discrete {
                tree,
                commands: commands.clone(),
            },
        }
    }

    /// Samples an action for the tree input `x`: writes what the batch stores (the clipped
    /// action, or the action index as `f32`) into `stored` and what the plant gets into `action`.
    pub fn sample(&self, x: &[f32], rng: &mut TrainRng, stored: &mut [f32], action: &mut [f32]) {
        match (self, self.tree().leaf(x)) {
            (Policy::Continuous { low, high, .. }, Ok(Leaf::Continuous { mean, std })) => {
                gaussian::sample_clipped(mean, std, low, high, rng, action);
                stored.copy_from_slice(action);
            }
            (Policy::Discrete { commands, .. }, Ok(Leaf::Discrete { probs, .. })) => {
                let i = sample_categorical(probs, rng);
                stored[0] = i as f32;
                action.copy_from_slice(&commands[i.min(commands.len() - 1)]);
            }
            // A tree of another kind cannot be built into a policy; a lookup cannot fail on an
            // observation of the tree's own width.
            _ => unreachable!("the policy's tree matches its action space"),
        }
    }

    /// The deterministic action: the leaf means, or the argmax action's command.
    pub fn deterministic_action(&self, x: &[f32], action: &mut [f32]) {
        match (self, self.tree().leaf(x)) {
            (Policy::Continuous { .. }, Ok(Leaf::Continuous { mean, .. })) => action.copy_from_slice(mean),
            (Policy::Discrete { commands, .. }, Ok(Leaf::Discrete { action: i, .. })) => {
                action.copy_from_slice(&commands[i.min(commands.len() - 1)]);
            }
            _ => unreachable!("the policy's tree matches its action space"),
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
