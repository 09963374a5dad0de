//! Reward-driven refinement of a fixed tree structure: coordinate search over the thresholds of
//! every split and over the leaves (a continuous leaf's means, a discrete leaf's argmax action),
//! judged on the mean return of the deterministic tree over one fixed set of selection start
//! states. The structure (which feature each split reads, the shape) never changes, so the tree
//! is as readable as before.
//!
//! A move is kept only when it strictly improves the selection return, so the refined tree is
//! never worse on those episodes than the one given. The held-out return (the final evaluation's
//! start states, which the search never sees) is reported separately.
//!
//! Threshold candidates come from the states the current tree visits on the selection episodes:
//! the midpoints between consecutive distinct values of the split's feature, taken at rank
//! offsets 1, 2, 4, … on either side of the current threshold (a step schedule in rank space,
//! so it needs no scale per feature). The candidates are recomputed after every round, since a
//! new tree visits other states. Everything runs on one thread in a fixed order: a pure function
//! of the tree, the plant, the seed and the options.
//!
//! A search can stop and go on ([`refine_from`]): after every coordinate (a split's thresholds,
//! a leaf) its whole state is a [`SearchState`] (the tree reached, the best score, the counts,
//! and within a round the tree the round started from, whose visited states give the threshold
//! candidates), so a search resumed from the last state it handed out ends in the tree it would
//! have ended in without stopping. A stop asked for mid-coordinate loses that coordinate only
//! (on the lander, a split's 30-odd candidates; a round there is over a thousand).

use crate::error::Error;
use crate::rng::Stream;
use crate::sim::plant::{Plant, PlantState};
use crate::sim::policy::{Policy, tree_input};
use crate::sim::rollout::{evaluate, evaluate_with, final_start_states, mean, start_states};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::tree::{LeafKind, Node, OwnedTree, argmax};
use serde::{Deserialize, Serialize};

/// What to search and for how long.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RefineOptions {
    /// Selection episodes (start states of the `Selection` stream of the seed).
    pub episodes: usize,
    /// At most this many candidate trees evaluated.
    pub budget: usize,
    /// Rounds over every coordinate (a round without an improvement ends the search).
    pub rounds: usize,
    /// Also tune the leaves (continuous means, discrete argmax actions), not only thresholds.
    pub leaves: bool,
    /// Episodes of the held-out final evaluation.
    pub final_episodes: usize,
    /// Screen each candidate on the first this many selection episodes: only one strictly
    /// better there than the current tree runs the rest (and is kept only if strictly better on
    /// all of them). `None` (or a count not below `episodes`) judges every candidate on all.
    pub screen: Option<usize>,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions {
            episodes: crate::config::POLISH_EPISODES,
            budget: 4000,
            rounds: 8,
            leaves: true,
            final_episodes: 1000,
            screen: None,
        }
    }
}

/// A screened head of `k` episodes screens a search of `n`: at least one, and some left after it.
pub fn screen_fits(k: usize, n: usize) -> bool {
    k > 0 && k < n
}

impl RefineOptions {
    /// The screened head in effect on `n` selection episodes: `screen` when it
    /// [fits](screen_fits), else none.
    pub fn screen_on(&self, n: usize) -> Option<usize> {
        self.screen.filter(|&k| screen_fits(k, n))
    }
}

/// What a refinement did.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineReport {
    /// Mean return on the selection start states, before.
    pub search_before: f64,
    /// After (never below `search_before`).
    pub search_after: f64,
    /// Mean return on the held-out final start states, before.
    pub final_before: f64,
    /// After.
    pub final_after: f64,
    /// Its standard error after.
    pub final_sem_after: f64,
    /// Thresholds moved.
    pub threshold_moves: usize,
    /// Leaves changed.
    pub leaf_moves: usize,
    /// Trees evaluated (the given one included).
    pub evaluations: usize,
    /// The screened head's episodes, when the search screened its candidates.
    pub screen: Option<usize>,
}

/// What [`refine_on`] returns: the refined policy, its score and the search's counts.
#[derive(Clone, Debug, PartialEq)]
pub struct Refined {
    /// The refined policy (the given one when nothing improved).
    pub policy: Policy,
    /// The given policy's mean return on the search start states.
    pub before: f64,
    /// The refined policy's.
    pub after: f64,
    /// Thresholds moved.
    pub threshold_moves: usize,
    /// Leaves changed.
    pub leaf_moves: usize,
    /// Trees evaluated.
    pub evaluations: usize,
    /// Rounds run (the last one cut short by the budget included).
    pub rounds: usize,
}

/// Refines `policy` on the selection start states of `seed` and reports the held-out return on
/// the final start states of `seed`. A plant that fails (the gymnasium bridge) is an error.
pub fn refine(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    seed: u64,
    options: &RefineOptions,
) -> Result<(Policy, RefineReport), Error> {
    crate::sim::failure::catch_plant_failure(|| {
        let search = start_states(plant, seed, Stream::Selection, options.episodes);
        let r = refine_on(plant, policy, encoding, &search, options)?;
        let finals = final_start_states(plant, seed, options.final_episodes);
        let before = evaluate(plant, policy, encoding, &finals, 0.99);
        let after = evaluate(plant, &r.policy, encoding, &finals, 0.99);
        let report = RefineReport {
            search_before: r.before,
            search_after: r.after,
            final_before: before.mean_return(),
            final_after: after.mean_return(),
            final_sem_after: after.sem_return(),
            threshold_moves: r.threshold_moves,
            leaf_moves: r.leaf_moves,
            evaluations: r.evaluations,
            screen: options.screen_on(options.episodes),
        };
        Ok((r.policy, report))
    })
    .map_err(|failure| Error::Plant(failure.0))?
}

/// The leaf-mean steps of [`crate::algo::polish`], as fractions of a quarter of the box.
const MEAN_STEPS: [f32; 5] = [0.5, 0.25, 0.1, 0.05, 0.02];

/// The search itself on the caller's start states (no held-out evaluation), from the start to
/// its end.
pub fn refine_on(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    search: &[PlantState],
    options: &RefineOptions,
) -> Result<Refined, Error> {
    let hooks = SearchHooks {
        after_step: &mut |_| Ok(()),
        stop: &|| false,
    };
    match refine_from(plant, policy, encoding, search, options, None, hooks)? {
        SearchEnd::Finished(r) => Ok(r),
        SearchEnd::Stopped(_) => Err(Error::Policy("refinement stopped without being asked to".into())),
    }
}

/// Where a search stands between two coordinates: everything the rest of the search needs, so
/// that [`refine_from`] resumed from it ends in the same tree as a search that never stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchState {
    /// The current tree's nodes (the given tree's shape, thresholds moved).
    pub nodes: Vec<Node>,
    /// Its leaf parameters.
    pub params: Vec<f32>,
    /// The given tree's mean return on the search start states.
    pub before: f64,
    /// The current tree's (the best so far).
    pub best: f64,
    /// Rounds finished.
    pub rounds_done: usize,
    /// Thresholds moved so far.
    pub threshold_moves: usize,
    /// Leaves changed so far.
    pub leaf_moves: usize,
    /// Trees evaluated so far (the given one included).
    pub evaluations: usize,
    /// The search is over: a round without an improvement, or the rounds or the budget spent.
    pub finished: bool,
    /// The round in flight, when the state was taken between two of its coordinates (`None`
    /// between two rounds).
    pub round: Option<RoundCursor>,
}

/// How far the round in flight got: its coordinates are the splits in node order, then the
/// leaves, each tried in turn against the tree the earlier ones left.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoundCursor {
    /// The nodes of the tree the round started from: the states it visits give the round's
    /// threshold candidates.
    pub nodes: Vec<Node>,
    /// Its leaf parameters.
    pub params: Vec<f32>,
    /// Coordinates the round has finished (at least one, fewer than the round has).
    pub coordinates_done: usize,
    /// Whether the round kept a move so far (a round that keeps none ends the search).
    pub improved: bool,
}

/// How [`refine_from`] ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SearchEnd {
    /// The search is over.
    Finished(Refined),
    /// Stopped at the caller's request; the last state handed to `after_step` (or the starting
    /// state), from which it can go on.
    Stopped(SearchState),
}

/// What a resumable search reports to its caller, and asks it.
pub struct SearchHooks<'a> {
    /// Called with the state after every coordinate and every round (the last state
    /// `finished`): where a caller writes its checkpoint. An error ends the search with it.
    pub after_step: &'a mut dyn FnMut(&SearchState) -> Result<(), Error>,
    /// Asked before every evaluation: `true` stops the search (the coordinate in flight is
    /// lost).
    pub stop: &'a dyn Fn() -> bool,
}

impl std::fmt::Debug for SearchHooks<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SearchHooks").finish_non_exhaustive()
    }
}

/// [`refine_on`], starting from `from` (a [`SearchState`] of an earlier search of the same tree,
/// plant, start states and options) or from the given tree, with `hooks` to checkpoint and stop.
pub fn refine_from(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    search: &[PlantState],
    options: &RefineOptions,
    from: Option<SearchState>,
    hooks: SearchHooks<'_>,
) -> Result<SearchEnd, Error> {
    let tree = policy.tree();
    let (obs_dim, kind) = (tree.obs_dim(), tree.kind());
    let build = |nodes: &[Node], params: &[f32]| -> Result<Policy, Error> {
        let t = OwnedTree::new(obs_dim, kind, nodes.to_vec(), params.to_vec())
            .map_err(|e| Error::Plant(format!("refinement built an invalid tree: {e}")))?;
        Ok(policy.with_tree(t))
    };
    let score = |p: &Policy| evaluate(plant, p, encoding, search, 0.99).mean_return();
    // Screening splits the start states into a head, which every candidate runs, and a tail,
    // which only a candidate better on the head runs; the full score is the mean of the
    // concatenated returns, so it is bit for bit the unscreened score of the same tree.
    let screen = options.screen_on(search.len());
    let head_score = |p: &Policy, k: usize| mean(&evaluate(plant, p, encoding, &search[..k], 0.99).returns);
    let splits: Vec<usize> = (0..tree.nodes().len())
        .filter(|&i| matches!(tree.nodes()[i], Node::Split { .. }))
        .collect();
    // The box of a continuous policy's actions, which bounds its leaf means.
    let bounds = match policy {
        Policy::Continuous { low, high, .. } => Some((low.clone(), high.clone())),
        _ => None,
    };
    // A round's coordinates: every split, then every leaf when the leaves are tuned and the
    // policy's kind has a move for them (the arms of the leaf match below).
    let leaf_moves_exist = matches!(
        (&bounds, kind),
        (Some(_), LeafKind::Continuous { .. }) | (None, LeafKind::Discrete { .. })
    );
    let coordinates = splits.len()
        + if options.leaves && leaf_moves_exist {
            tree.n_leaves()
        } else {
            0
        };
    let start = match from {
        Some(state) => {
            let fits = |n: &[Node], p: &[f32]| n.len() == tree.nodes().len() && p.len() == tree.params().len();
            if !fits(&state.nodes, &state.params) {
                return Err(Error::Checkpoint(format!(
                    "a refinement state of {} nodes and {} leaf parameters does not fit a tree of {} and {}",
                    state.nodes.len(),
                    state.params.len(),
                    tree.nodes().len(),
                    tree.params().len()
                )));
            }
            if let Some(c) = &state.round
                && (!fits(&c.nodes, &c.params) || c.coordinates_done == 0 || c.coordinates_done >= coordinates)
            {
                return Err(Error::Checkpoint(format!(
                    "a refinement state mid-round ({} of {} coordinates done, from a tree of {} nodes and {} \
                         leaf parameters) does not fit a tree of {} nodes and {}, whose rounds have {coordinates}",
                    c.coordinates_done,
                    coordinates,
                    c.nodes.len(),
                    c.params.len(),
                    tree.nodes().len(),
                    tree.params().len()
                )));
            }
            state
        }
        None => {
            let before = score(policy);
            SearchState {
                nodes: tree.nodes().to_vec(),
                params: tree.params().to_vec(),
                before,
                best: before,
                rounds_done: 0,
                threshold_moves: 0,
                leaf_moves: 0,
                evaluations: 1,
                finished: false,
                round: None,
            }
        }
    };
    let (before, mut best) = (start.before, start.best);
    let (mut threshold_moves, mut leaf_moves, mut evaluations) =
        (start.threshold_moves, start.leaf_moves, start.evaluations);
    let mut nodes = start.nodes.clone();
    let mut params = start.params.clone();
    let mut current = build(&nodes, &params)?;
    // The current tree's mean on the screened head (recomputed on a resume: a pure function of
    // the tree, so the search goes on as it would have).
    let mut best_head = match screen {
        Some(k) => head_score(&current, k),
        None => f64::NAN,
    };
    // The last state handed to `after_step` (or the start): what a stop returns.
    let mut saved = start;
    // Try one candidate: keep it on a strict improvement.
    macro_rules! attempt {
        ($out:lifetime, $cand_nodes:expr, $cand_params:expr) => {{
            if evaluations >= options.budget {
                break $out;
            }
            if (hooks.stop)() {
                return Ok(SearchEnd::Stopped(saved));
            }
            let candidate = build(&$cand_nodes, &$cand_params)?;
            evaluations += 1;
            let kept = match screen {
                None => {
                    let s = score(&candidate);
                    (s > best).then_some((s, f64::NAN))
                }
                Some(k) => {
                    let mut returns = evaluate(plant, &candidate, encoding, &search[..k], 0.99).returns;
                    let head = mean(&returns);
                    if head > best_head {
                        returns.extend(evaluate(plant, &candidate, encoding, &search[k..], 0.99).returns);
                        let s = mean(&returns);
                        (s > best).then_some((s, head))
                    } else {
                        None
                    }
                }
            };
            if let Some((s, head)) = kept {
                best = s;
                best_head = head;
                current = candidate;
                true
            } else {
                false
            }
        }};
    }
    // Rounds begun: a round the budget cuts short counts as run.
    let first = saved.rounds_done;
    let mut begun = first;
    'search: for round in first..options.rounds {
        if saved.finished {
            break;
        }
        if (hooks.stop)() {
            return Ok(SearchEnd::Stopped(saved));
        }
        begun = round + 1;
        // A round resumed mid-way goes on from its cursor, with the candidates of the tree it
        // started from.
        let (round_nodes, round_params, from_coordinate, mut improved) = match saved.round.clone() {
            Some(c) => (c.nodes, c.params, c.coordinates_done, c.improved),
            None => (nodes.clone(), params.clone(), 0, false),
        };
        let visited = if from_coordinate < splits.len() {
            visited_values(plant, &build(&round_nodes, &round_params)?, encoding, search)
        } else {
            Vec::new()
        };
        for coordinate in from_coordinate..coordinates {
            if let Some(&i) = splits.get(coordinate) {
                // Always a split: moves keep the tree's shape.
                if let Node::Split { feature, threshold, .. } = nodes[i] {
                    for t in threshold_candidates(&visited[feature as usize], threshold) {
                        let mut cand = nodes.clone();
                        if let Node::Split { threshold: th, .. } = &mut cand[i] {
                            *th = t;
                        }
                        if attempt!('search, cand, params) {
                            nodes = cand;
                            threshold_moves += 1;
                            improved = true;
                        }
                    }
                }
            } else {
                let leaf = coordinate - splits.len();
                match (&bounds, kind) {
                    (Some((low, high)), LeafKind::Continuous { dim }) => {
                        let dim = dim as usize;
                        for j in 0..dim {
                            let at = 2 * dim * leaf + j;
                            let scale = (high[j] - low[j]) / 4.0;
                            for step in MEAN_STEPS {
                                for sign in [1.0f32, -1.0] {
                                    let old = params[at];
                                    let mut new = (old + sign * step * scale).clamp(low[j], high[j]);
                                    if let Some(fp) = encoding {
                                        new = fp.dequantize(fp.quantize(new)).clamp(low[j], high[j]);
                                    }
                                    if new == old {
                                        continue;
                                    }
                                    let mut cand = params.clone();
                                    cand[at] = new;
                                    if attempt!('search, nodes, cand) {
                                        params = cand;
                                        leaf_moves += 1;
                                        improved = true;
                                    }
                                }
                            }
                        }
                    }
                    (None, LeafKind::Discrete { n_actions }) => {
                        let k = n_actions as usize;
                        for a in 0..k {
                            let probs = &params[k * leaf..k * (leaf + 1)];
                            let top = argmax(probs);
                            if a == top {
                                continue;
                            }
                            // The argmax becomes `a` by swapping the two probabilities (the leaf's
                            // distribution keeps its values, so it stays readable).
                            let mut cand = params.clone();
                            cand.swap(k * leaf + a, k * leaf + top);
                            if argmax(&cand[k * leaf..k * (leaf + 1)]) != a {
                                continue;
                            }
                            if attempt!('search, nodes, cand) {
                                params = cand;
                                leaf_moves += 1;
                                improved = true;
                            }
                        }
                    }
                    // No leaf coordinates for a policy whose kind has no leaf moves.
                    _ => {}
                }
            }
            if coordinate + 1 < coordinates {
                saved = SearchState {
                    nodes: nodes.clone(),
                    params: params.clone(),
                    before,
                    best,
                    rounds_done: round,
                    threshold_moves,
                    leaf_moves,
                    evaluations,
                    finished: false,
                    round: Some(RoundCursor {
                        nodes: round_nodes.clone(),
                        params: round_params.clone(),
                        coordinates_done: coordinate + 1,
                        improved,
                    }),
                };
                (hooks.after_step)(&saved)?;
            }
        }
        let finished = !improved || round + 1 == options.rounds;
        saved = SearchState {
            nodes: nodes.clone(),
            params: params.clone(),
            before,
            best,
            rounds_done: round + 1,
            threshold_moves,
            leaf_moves,
            evaluations,
            finished,
            round: None,
        };
        (hooks.after_step)(&saved)?;
    }
    if !saved.finished {
        // The budget ended the search mid-round (or there were no rounds to run).
        saved = SearchState {
            nodes,
            params,
            before,
            best,
            rounds_done: begun,
            threshold_moves,
            leaf_moves,
            evaluations,
            finished: true,
            round: None,
        };
        (hooks.after_step)(&saved)?;
    }
    Ok(SearchEnd::Finished(Refined {
        policy: current,
        before,
        after: best,
        threshold_moves,
        leaf_moves,
        evaluations,
        rounds: saved.rounds_done,
    }))
}

/// Per feature, the sorted distinct values (what the tree sees) on the states `policy` visits
/// from `starts`.
fn visited_values(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    starts: &[PlantState],
) -> Vec<Vec<f32>> {
    let mut values = vec![Vec::new(); plant.obs_dim()];
    let mut x = vec![0.0f32; plant.obs_dim()];
    evaluate_with(plant, starts, 0.99, |obs, action| {
        x.copy_from_slice(obs);
        tree_input(&mut x, encoding);
        for (f, v) in x.iter().enumerate() {
            if v.is_finite() {
                values[f].push(*v);
            }
        }
        policy.deterministic_action(&x, action);
    });
    for v in &mut values {
        v.sort_by(f32::total_cmp);
        v.dedup();
    }
    values
}

/// Thresholds to try for a split at `t` on a feature whose visited values are `sorted`: the
/// midpoints between neighbours at rank offsets 1, 2, 4, … on either side of `t`, nearest first,
/// each a threshold that sends a different set of visited states left.
fn threshold_candidates(sorted: &[f32], t: f32) -> Vec<f32> {
    if sorted.len() < 2 {
        return Vec::new();
    }
    // `cut` = number of visited values <= t: the current threshold sits between sorted[cut-1]
    // and sorted[cut]. A candidate at cut c lies between sorted[c-1] and sorted[c].
    let cut = sorted.partition_point(|v| *v <= t);
    let midpoint = |c: usize| {
        let (a, b) = (sorted[c - 1], sorted[c]);
        let m = a / 2.0 + b / 2.0;
        // Keep a <= m < b so that the cut is exactly c.
        if m < b && m >= a { m } else { a }
    };
    let mut out = Vec::new();
    let mut offset = 1usize;
    while offset < sorted.len() {
        if let Some(c) = cut.checked_add(offset).filter(|c| *c < sorted.len()) {
            out.push(midpoint(c));
        }
        if let Some(c) = cut.checked_sub(offset).filter(|c| *c >= 1) {
            out.push(midpoint(c));
        }
        offset *= 2;
    }
    out
}

#[cfg(test)]
mod tests;
