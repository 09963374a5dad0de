//! The compiled policy (`build.rs`: the checked-in tree.json through dtpo-codegen) against
//! dtpo-core's interpreter reading the same file: the same leaf means, bit for bit, on every
//! threshold and its `f32` neighbours, the special values, and random rows; and the same returns
//! when either flies the arm.

use dtpo_core::env::Env;
use dtpo_core::format::{ReadOptions, TreeActions, TreeDocument, read_tree_json};
use dtpo_core::tree::Leaf;
use dtpo_tests::inputs::{SPECIAL_F32, for_each_row, pick_f32, threshold_probes};
use dtpo_train::sim::plant::{EnvPlant, Plant};
use dtpo_train::sim::policy::Policy;
use dtpo_train::sim::rollout;
use dtpo_train::sim::rollout::final_start_states;
use planar_arm_example::arm::PlanarArm;
use planar_arm_example::{policy, spec};

const TREE_JSON: &str = include_str!("../tree.json");

fn doc() -> TreeDocument {
    read_tree_json(TREE_JSON.as_bytes(), ReadOptions { strict: true }).expect("tree.json")
}

#[test]
fn the_checked_in_tree_is_a_two_torque_tree_for_this_arm() {
    let doc = doc();
    assert_eq!(doc.env, PlanarArm::ID);
    assert!(doc.features.iter().map(String::as_str).eq(spec::FEATURES));
    assert!(doc.tree.n_leaves() <= 16, "{} leaves", doc.tree.n_leaves());
    let TreeActions::Continuous { low, high } = &doc.action else {
        panic!("a discrete tree: {:?}", doc.action)
    };
    assert_eq!((low.as_slice(), high.as_slice()), (&[-1.0f32; 2][..], &[1.0f32; 2][..]));
    assert_eq!((policy::OBS_DIM, policy::ACT_DIM), (8, 2));
    assert_eq!(policy::FEATURES, spec::FEATURES);
}

#[test]
fn the_compiled_policy_returns_the_interpreters_leaf_means_bit_for_bit() {
    let doc = doc();
    let probes = threshold_probes(&doc);
    let mut mismatches = Vec::new();
    let rows = for_each_row(
        &probes,
        &SPECIAL_F32,
        200_000,
        14,
        |rng, f| pick_f32(rng, &probes[f]),
        |row| {
            let Leaf::Continuous { mean, .. } = doc.tree.leaf(row).unwrap() else {
                unreachable!("a continuous tree")
            };
            let got = policy::act(row.try_into().unwrap());
            if got.map(f32::to_bits)[..] != mean.iter().map(|m| m.to_bits()).collect::<Vec<_>>()[..] {
                mismatches.push((row.to_vec(), got, mean.to_vec()));
            }
        },
    );
    assert!(rows > 200_000);
    assert!(
        mismatches.is_empty(),
        "{} of {rows} rows differ, e.g. {:?}",
        mismatches.len(),
        mismatches[0]
    );
}

#[test]
fn the_compiled_policy_flies_the_arm_as_the_interpreted_tree_does() {
    let doc = doc();
    let plant = EnvPlant::new(PlanarArm::default());
    let starts = final_start_states(&plant, 1, 20);
    let TreeActions::Continuous { low, high } = doc.action.clone() else {
        unreachable!()
    };
    let tree = Policy::Continuous {
        tree: doc.tree.clone(),
        low,
        high,
    };
    let interpreted = rollout::evaluate(&plant, &tree, None, &starts, 0.99);
    let compiled = rollout::evaluate_with(&plant, &starts, 0.99, |obs, action| {
        action.copy_from_slice(&policy::act(obs.try_into().unwrap()))
    });
    assert_eq!(compiled, interpreted);
    assert_eq!(plant.obs_dim(), policy::OBS_DIM);
    // The checked-in tree is the trained one, not a placeholder: the README's run measured
    // −27.1 over 1 000 episodes against −184.8 with zero torque.
    let zero = rollout::evaluate_with(&plant, &starts, 0.99, |_, a| a.fill(0.0));
    assert!(
        compiled.mean_return() > zero.mean_return() + 100.0,
        "compiled {} vs zero torque {}",
        compiled.mean_return(),
        zero.mean_return()
    );
}
