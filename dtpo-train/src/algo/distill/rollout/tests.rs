//! The rollout teacher: never worse than its base tree, exact on its Q-values, and refused on
//! a plant it cannot look ahead in.

use super::*;
use crate::rng::Stream;
use crate::sim::plant::EnvPlant;
use crate::sim::rollout::{evaluate, start_states};
use dtpo_core::env::{MountainCar, MountainCarContinuous};
use dtpo_core::tree::{LeafKind, Node, OwnedTree};

/// MountainCar's "always push right" (action 2), one leaf.
fn push_right() -> Policy {
    let tree = OwnedTree::new(
        2,
        LeafKind::Discrete { n_actions: 3 },
        vec![Node::Leaf { leaf: 0 }],
        vec![0.1, 0.1, 0.8],
    )
    .unwrap();
    Policy::Discrete {
        tree,
        commands: vec![vec![0.0], vec![1.0], vec![2.0]],
    }
}

/// MountainCar's "push the way it moves" (left when the velocity is ≤ 0), two leaves: it
/// reaches the flag, but pushes left first from every start, where right is sometimes sooner.
pub(crate) fn follow_velocity() -> Policy {
    let nodes = vec![
        Node::Split {
            feature: 1,
            threshold: 0.0,
            left: 1,
            right: 2,
        },
        Node::Leaf { leaf: 0 },
        Node::Leaf { leaf: 1 },
    ];
    let tree = OwnedTree::new(
        2,
        LeafKind::Discrete { n_actions: 3 },
        nodes,
        vec![0.8, 0.1, 0.1, 0.1, 0.1, 0.8],
    )
    .unwrap();
    Policy::Discrete {
        tree,
        commands: vec![vec![0.0], vec![1.0], vec![2.0]],
    }
}

/// The rollout policy's return from `start`, acting greedily on its labels at every step.
fn rollout_return(plant: &dyn Plant, teacher: &mut RolloutTeacher, start: &crate::sim::plant::PlantState) -> f64 {
    let mut env = plant.clone_box();
    env.restore(start).unwrap();
    let mut obs = vec![0.0f32; plant.obs_dim()];
    env.observation(&mut obs);
    let mut action = vec![0.0f32; 1];
    let mut ret = 0.0;
    loop {
        teacher.label(env.as_ref(), &obs.clone(), &mut action);
        let step = env.step(&action, &mut obs);
        ret += step.reward;
        if step.done() {
            return ret;
        }
    }
}

#[test]
fn the_rollout_policy_is_never_worse_than_its_base_from_any_start() {
    let plant = EnvPlant::boxed(MountainCar::default());
    let base = follow_velocity();
    let mut teacher = RolloutTeacher::new(plant.as_ref(), base.clone()).unwrap();
    let starts = start_states(plant.as_ref(), 3, Stream::Selection, 8);
    let mut better = 0;
    for s in &starts {
        let b = evaluate(plant.as_ref(), &base, None, std::slice::from_ref(s), 1.0).mean_return();
        let r = rollout_return(plant.as_ref(), &mut teacher, s);
        assert!(r >= b, "rollout {r} < base {b}");
        better += usize::from(r > b);
    }
    assert!(better > 0, "the rollout never improved on following the velocity");
}

#[test]
fn labels_are_the_base_action_on_ties_and_weights_the_q_gap() {
    let plant = EnvPlant::boxed(MountainCar::default());
    let mut teacher = RolloutTeacher::new(plant.as_ref(), push_right()).unwrap();
    let mut env = plant.clone_box();
    let mut rng = crate::rng::stream(1, Stream::Rollout, 0);
    let mut obs = vec![0.0f32; 2];
    env.reset(&mut rng, &mut obs);
    let mut action = [9.0f32];
    let w = teacher.label(env.as_ref(), &obs, &mut action);
    // From a start in the valley no action followed by pushing right reaches the flag: every
    // Q is −200, the label is the base's own action and the gap is 0.
    assert_eq!((action[0], w), (2.0, 0.0));
    // The state it was asked about is untouched.
    let mut again = vec![0.0f32; 2];
    env.observation(&mut again);
    assert_eq!(again, obs);
}

#[test]
fn a_plant_with_continuous_actions_is_refused() {
    let plant = EnvPlant::boxed(MountainCarContinuous::default());
    let base = Policy::initial_continuous(2, vec![-1.0], vec![1.0]);
    let e = RolloutTeacher::new(plant.as_ref(), base).unwrap_err().to_string();
    assert!(e.contains("discrete actions"), "{e}");
}
