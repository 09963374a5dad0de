//! Leaf polishing: after training, tune a DTPO-c tree's leaf means by coordinate search on one
//! fixed set of start states, without touching its structure. The tree keeps every split; only
//! the torques change, so it is as readable as before. The result is scored on the final
//! evaluation's start states, which the search never sees.

use crate::error::Error;
use crate::rng::Stream;
use crate::sim::plant::Plant;
use crate::sim::policy::Policy;
use crate::sim::rollout::evaluate;
use crate::sim::rollout::{final_start_states, start_states};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::tree::{LeafKind, OwnedTree};

/// What a polish did.
#[derive(Clone, Debug, PartialEq)]
pub struct PolishReport {
    /// Mean return on the search's start states, before and after.
    pub search_before: f64,
    /// After.
    pub search_after: f64,
    /// Mean return on the held-out final start states, before.
    pub final_before: f64,
    /// After.
    pub final_after: f64,
    /// Its standard error after.
    pub final_sem_after: f64,
    /// Leaf means changed.
    pub moves: usize,
    /// Trees evaluated.
    pub evaluations: usize,
}

/// Coordinate search on the leaf means: for every leaf, try moving its mean by each step (largest
/// first) and keep a move when the mean return on `episodes` search start states improves.
/// A plant that fails (the gymnasium bridge died or timed out) is an error.
pub fn polish(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    seed: u64,
    episodes: usize,
    rounds: usize,
    final_episodes: usize,
) -> Result<(Policy, PolishReport), Error> {
    crate::sim::failure::catch_plant_failure(|| {
        polish_unguarded(plant, policy, encoding, seed, episodes, rounds, final_episodes)
    })
    .map_err(|failure| Error::Plant(failure.0))?
}

fn polish_unguarded(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    seed: u64,
    episodes: usize,
    rounds: usize,
    final_episodes: usize,
) -> Result<(Policy, PolishReport), Error> {
    let Policy::Continuous { tree, low, high } = policy else {
        return Err(Error::Policy(
            "polishing tunes continuous leaf means; this is a discrete tree".into(),
        ));
    };
    let LeafKind::Continuous { dim } = tree.kind() else {
        return Err(Error::Policy(
            "polishing tunes continuous leaf means; this is a discrete tree".into(),
        ));
    };
    let dim = dim as usize;
    let search = start_states(plant, seed, Stream::Selection, episodes);
    let finals = final_start_states(plant, seed, final_episodes);
    let score = |p: &Policy| evaluate(plant, p, encoding, &search, 0.99).mean_return();
    // The steps were tuned on Pendulum's [−2, 2]; other ranges scale them (by exactly 1 there).
    let scale: Vec<f32> = low.iter().zip(high).map(|(l, h)| (h - l) / 4.0).collect();
    let mut params = tree.params().to_vec();
    let build = |params: &[f32]| -> Result<Policy, Error> {
        let t = OwnedTree::new(tree.obs_dim(), tree.kind(), tree.nodes().to_vec(), params.to_vec())
            .map_err(|e| Error::Policy(format!("the polished tree: {e}")))?;
        Ok(policy.with_tree(t))
    };
    let mut best = score(policy);
    let search_before = best;
    let (mut moves, mut evaluations) = (0, 1);
    for _ in 0..rounds {
        let mut improved = false;
        for (leaf, j) in (0..tree.n_leaves()).flat_map(|leaf| (0..dim).map(move |j| (leaf, j))) {
            let at = 2 * dim * leaf + j;
            for step in [0.5f32, 0.25, 0.1, 0.05, 0.02] {
                for sign in [1.0f32, -1.0] {
                    let old = params[at];
                    let mut new = (old + sign * step * scale[j]).clamp(low[j], high[j]);
                    if let Some(fp) = encoding {
                        new = fp.dequantize(fp.quantize(new)).clamp(low[j], high[j]);
                    }
                    if new == old {
                        continue;
                    }
                    params[at] = new;
                    let candidate = build(&params)?;
                    let s = score(&candidate);
                    evaluations += 1;
                    if s > best {
                        best = s;
                        moves += 1;
                        improved = true;
                    } else {
                        params[at] = old;
                    }
                }
            }
        }
        if !improved {
            break;
        }
    }
    let polished = build(&params)?;
    let before = evaluate(plant, policy, encoding, &finals, 0.99);
    let after = evaluate(plant, &polished, encoding, &finals, 0.99);
    Ok((
        polished,
        PolishReport {
            search_before,
            search_after: best,
            final_before: before.mean_return(),
            final_after: after.mean_return(),
            final_sem_after: after.sem_return(),
            moves,
            evaluations,
        },
    ))
}
