use super::*;
use crate::sim::plant::EnvPlant;
use dtpo_core::env::{CartPole, Pendulum};
use proptest::prelude::*;

/// A tree of one split (two leaves) or three (four leaves) with the given features and
/// thresholds, and leaf parameters `leaf(i)`.
fn small_tree(
    obs_dim: usize,
    kind: LeafKind,
    deep: bool,
    f: &[u32],
    t: &[f32],
    leaf: &dyn Fn(usize) -> Vec<f32>,
) -> OwnedTree {
    let s = |i: usize, left: u32, right: u32| Node::Split {
        feature: f[i] % obs_dim as u32,
        threshold: t[i],
        left,
        right,
    };
    let (nodes, leaves) = if deep {
        (
            vec![
                s(0, 1, 4),
                s(1, 2, 3),
                Node::Leaf { leaf: 0 },
                Node::Leaf { leaf: 1 },
                s(2, 5, 6),
                Node::Leaf { leaf: 2 },
                Node::Leaf { leaf: 3 },
            ],
            4,
        )
    } else {
        (vec![s(0, 1, 2), Node::Leaf { leaf: 0 }, Node::Leaf { leaf: 1 }], 2)
    };
    let params = (0..leaves).flat_map(leaf).collect();
    OwnedTree::new(obs_dim, kind, nodes, params).expect("a valid small tree")
}

fn options(budget: usize) -> RefineOptions {
    RefineOptions {
        episodes: 3,
        budget,
        rounds: 3,
        leaves: true,
        final_episodes: 5,
        screen: None,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Never worse on its own selection episodes, whatever the tree and plant.
    #[test]
    fn refinement_never_returns_a_worse_tree_on_its_selection_episodes(
        deep in any::<bool>(),
        features in proptest::collection::vec(0u32..8, 3),
        thresholds in proptest::collection::vec(-1.0f32..1.0, 3),
        values in proptest::collection::vec(0.0f32..1.0, 8),
        seed in 0u64..1000,
        discrete in any::<bool>(),
        screen in proptest::option::of(1usize..4),
    ) {
        let (plant, policy): (Box<dyn Plant>, Policy) = if discrete {
            let plant = EnvPlant::boxed(CartPole::default());
            let tree = small_tree(4, LeafKind::Discrete { n_actions: 2 }, deep, &features, &thresholds, &|i| {
                let p = values[i];
                vec![p, 1.0 - p]
            });
            (plant, Policy::Discrete { tree, commands: vec![vec![0.0], vec![1.0]] })
        } else {
            let plant = EnvPlant::boxed(Pendulum::default());
            let tree = small_tree(3, LeafKind::Continuous { dim: 1 }, deep, &features, &thresholds, &|i| {
                vec![4.0 * values[i] - 2.0, 0.5]
            });
            (plant, Policy::Continuous { tree, low: vec![-2.0], high: vec![2.0] })
        };
        let search = start_states(plant.as_ref(), seed, Stream::Selection, 3);
        let r = refine_on(plant.as_ref(), &policy, None, &search, &RefineOptions { screen, ..options(40) }).unwrap();
        let given = evaluate(plant.as_ref(), &policy, None, &search, 0.99).mean_return();
        let refined = evaluate(plant.as_ref(), &r.policy, None, &search, 0.99).mean_return();
        prop_assert_eq!(r.before.to_bits(), given.to_bits());
        prop_assert_eq!(r.after.to_bits(), refined.to_bits());
        prop_assert!(refined >= given, "{refined} < {given}");
        prop_assert!(r.evaluations <= 40);
        // The structure is kept: the same features in the same shape.
        let shape = |t: &OwnedTree| t.nodes().iter().map(|n| match *n {
            Node::Split { feature, left, right, .. } => (Some(feature), left, right),
            Node::Leaf { leaf } => (None, leaf, 0),
        }).collect::<Vec<_>>();
        prop_assert_eq!(shape(r.policy.tree()), shape(policy.tree()));
    }
}

#[test]
fn refinement_is_deterministic_and_reports_the_held_out_return_apart() {
    let plant = EnvPlant::new(CartPole::default());
    // Push left unless the pole leans right by more than 0.3 rad: the right rule (push towards
    // the lean) with a threshold past where the pole falls (0.21 rad).
    let tree = small_tree(4, LeafKind::Discrete { n_actions: 2 }, false, &[2], &[0.3], &|i| {
        if i == 0 { vec![0.6, 0.4] } else { vec![0.3, 0.7] }
    });
    let policy = Policy::Discrete {
        tree,
        commands: vec![vec![0.0], vec![1.0]],
    };
    let opts = RefineOptions {
        episodes: 5,
        budget: 200,
        rounds: 4,
        leaves: true,
        final_episodes: 20,
        screen: None,
    };
    let (a, ra) = refine(&plant, &policy, None, 3, &opts).unwrap();
    let (b, rb) = refine(&plant, &policy, None, 3, &opts).unwrap();
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    assert!(ra.search_after > ra.search_before, "{ra:?}");
    assert!(ra.threshold_moves > 0);
    assert!(ra.search_after > 2.0 * ra.search_before, "{ra:?}");
    let finals = final_start_states(&plant, 3, 20);
    let held_out = evaluate(&plant, &a, None, &finals, 0.99);
    assert_eq!(ra.final_after.to_bits(), held_out.mean_return().to_bits());
}

#[test]
fn candidates_cut_the_visited_values_differently_nearest_first() {
    let v = [0.0f32, 1.0, 2.0, 3.0, 4.0, 5.0];
    let c = threshold_candidates(&v, 2.5);
    // cut = 3: offsets 1 (cuts 4, 2), 2 (cuts 5, 1), 4 (none left inside).
    assert_eq!(c, vec![3.5, 1.5, 4.5, 0.5]);
    assert!(threshold_candidates(&[1.0], 0.0).is_empty());
}

/// The CartPole tree of the test above, and its plant.
fn leaning_cartpole() -> (EnvPlant<CartPole, 4, 1>, Policy) {
    let tree = small_tree(
        4,
        LeafKind::Discrete { n_actions: 2 },
        true,
        &[2, 3, 3],
        &[0.3, 0.5, -0.5],
        &|i| {
            if i % 2 == 0 { vec![0.6, 0.4] } else { vec![0.3, 0.7] }
        },
    );
    let policy = Policy::Discrete {
        tree,
        commands: vec![vec![0.0], vec![1.0]],
    };
    (EnvPlant::new(CartPole::default()), policy)
}

/// `refine_from` with a stop after `stop_after` stop checks; returns how it ended and every
/// state `after_step` saw.
fn stopped_search(
    plant: &dyn Plant,
    policy: &Policy,
    search: &[PlantState],
    opts: &RefineOptions,
    from: Option<SearchState>,
    stop_after: usize,
) -> (SearchEnd, Vec<SearchState>) {
    let asked = std::cell::Cell::new(0usize);
    let mut seen = Vec::new();
    let end = refine_from(
        plant,
        policy,
        None,
        search,
        opts,
        from,
        SearchHooks {
            after_step: &mut |s| {
                seen.push(s.clone());
                Ok(())
            },
            stop: &|| {
                asked.set(asked.get() + 1);
                asked.get() > stop_after
            },
        },
    )
    .unwrap();
    (end, seen)
}

/// The error `refine_from` refuses `state` with (a state of another search or tree).
fn refusal(
    plant: &dyn Plant,
    policy: &Policy,
    search: &[PlantState],
    opts: &RefineOptions,
    state: SearchState,
) -> String {
    let hooks = SearchHooks {
        after_step: &mut |_| Ok(()),
        stop: &|| false,
    };
    refine_from(plant, policy, None, search, opts, Some(state), hooks)
        .unwrap_err()
        .to_string()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]

    /// A search stopped anywhere and resumed from the last state it handed out ends in the
    /// tree, score and counts of a search that never stopped.
    #[test]
    fn a_stopped_refinement_resumes_to_the_tree_of_an_unstopped_one(
        stop_after in 0usize..160,
        budget in 20usize..120,
        screen in proptest::option::of(1usize..4),
    ) {
        let (plant, policy) = leaning_cartpole();
        let opts = RefineOptions { episodes: 4, budget, rounds: 4, leaves: true, final_episodes: 1, screen };
        let search = start_states(&plant, 5, Stream::Selection, 4);
        let whole = refine_on(&plant, &policy, None, &search, &opts).unwrap();
        let (end, seen) = stopped_search(&plant, &policy, &search, &opts, None, stop_after);
        let resumed = match end {
            SearchEnd::Finished(r) => {
                // Not stopped: the last state is the finished search.
                let last = seen.last().expect("a finished search reports its last round");
                prop_assert!(last.finished);
                prop_assert_eq!(last.evaluations, r.evaluations);
                r
            }
            SearchEnd::Stopped(state) => {
                // The state handed back is the last one checkpointed (or the start).
                match seen.last() {
                    Some(last) => prop_assert_eq!(last, &state),
                    None => prop_assert_eq!(state.rounds_done, 0),
                }
                prop_assert!(!state.finished);
                let (end, _) = stopped_search(&plant, &policy, &search, &opts, Some(state), usize::MAX);
                match end {
                    SearchEnd::Finished(r) => r,
                    SearchEnd::Stopped(_) => panic!("a search never asked to stop stopped"),
                }
            }
        };
        prop_assert_eq!(resumed, whole);
    }
}

#[test]
fn a_search_hands_out_a_state_after_every_coordinate_and_resumes_from_each_to_the_same_tree() {
    let (plant, policy) = leaning_cartpole();
    let opts = RefineOptions {
        episodes: 4,
        budget: 200,
        rounds: 4,
        leaves: true,
        final_episodes: 1,
        screen: Some(2),
    };
    let search = start_states(&plant, 5, Stream::Selection, 4);
    let (end, seen) = stopped_search(&plant, &policy, &search, &opts, None, usize::MAX);
    let SearchEnd::Finished(whole) = end else {
        panic!("not asked to stop")
    };
    // Every split, then every leaf (one coordinate per node): a state after each coordinate but
    // a round's last, then the round's own.
    let coordinates = policy.tree().nodes().len();
    assert_eq!(coordinates, 7);
    let mid: Vec<&SearchState> = seen.iter().filter(|s| s.round.is_some()).collect();
    // (The budget cuts the last round short.)
    for round in 0..whole.rounds - 1 {
        let within = mid.iter().filter(|s| s.rounds_done == round).count();
        assert_eq!(within, coordinates - 1, "round {round}: {seen:?}");
    }
    for s in &mid {
        let c = s.round.as_ref().unwrap();
        assert!((1..coordinates).contains(&c.coordinates_done), "{c:?}");
        assert!(!s.finished);
    }
    assert!(mid.iter().any(|s| s.round.as_ref().unwrap().improved), "{mid:?}");
    for (i, state) in seen.iter().enumerate().filter(|(_, s)| !s.finished) {
        let (end, _) = stopped_search(&plant, &policy, &search, &opts, Some(state.clone()), usize::MAX);
        assert_eq!(
            end,
            SearchEnd::Finished(whole.clone()),
            "resumed from state {i}: {state:?}"
        );
    }
    // A cursor past the round's coordinates belongs to another tree.
    let mut foreign = mid[0].clone();
    foreign.round.as_mut().unwrap().coordinates_done = coordinates;
    let e = refusal(&plant, &policy, &search, &opts, foreign);
    assert!(
        e.contains("7 of 7 coordinates done") && e.contains("does not fit"),
        "{e}"
    );
}

#[test]
fn a_finished_state_is_not_searched_again_and_a_foreign_one_is_refused() {
    let (plant, policy) = leaning_cartpole();
    let opts = RefineOptions {
        episodes: 4,
        budget: 200,
        rounds: 4,
        leaves: true,
        final_episodes: 1,
        screen: None,
    };
    let search = start_states(&plant, 5, Stream::Selection, 4);
    let (end, seen) = stopped_search(&plant, &policy, &search, &opts, None, usize::MAX);
    let SearchEnd::Finished(whole) = end else {
        panic!("not asked to stop")
    };
    assert!(whole.threshold_moves > 0, "{whole:?}");
    let last = seen.last().unwrap().clone();
    // Resumed from its finished state, nothing is evaluated and nothing reported again.
    let (end, again) = stopped_search(&plant, &policy, &search, &opts, Some(last.clone()), 0);
    assert_eq!(end, SearchEnd::Finished(whole));
    assert!(again.is_empty());
    let foreign = SearchState {
        params: vec![0.5; 2],
        ..last
    };
    let e = refusal(&plant, &policy, &search, &opts, foreign);
    assert!(e.contains("does not fit a tree"), "{e}");
}

#[test]
fn screening_never_scores_a_tree_differently_and_is_off_for_a_head_of_every_episode() {
    let (plant, policy) = leaning_cartpole();
    let search = start_states(&plant, 5, Stream::Selection, 6);
    let opts = |screen| RefineOptions {
        episodes: 6,
        budget: 300,
        rounds: 4,
        leaves: true,
        final_episodes: 1,
        screen,
    };
    let plain = refine_on(&plant, &policy, None, &search, &opts(None)).unwrap();
    // A head as long as the selection set is no screening at all.
    assert_eq!(
        refine_on(&plant, &policy, None, &search, &opts(Some(6))).unwrap(),
        plain
    );
    assert_eq!(
        refine_on(&plant, &policy, None, &search, &opts(Some(0))).unwrap(),
        plain
    );
    let screened = refine_on(&plant, &policy, None, &search, &opts(Some(2))).unwrap();
    assert!(screened.after > screened.before, "{screened:?}");
    // The same start score, bit for bit: screening changes which candidates run the tail,
    // never how a tree is scored.
    assert_eq!(screened.before.to_bits(), plain.before.to_bits());
    let full = evaluate(&plant, &screened.policy, None, &search, 0.99).mean_return();
    assert_eq!(screened.after.to_bits(), full.to_bits());
}
