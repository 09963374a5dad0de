//! A short training run on the arm through the library API, as a user would call it: the tree
//! it writes has two-dimensional leaves and flies the arm better than the single-leaf tree it
//! started from (both torques 0).

use dtpo_core::env::Env;
use dtpo_core::format::{ReadOptions, TreeActions, read_tree_json};
use dtpo_core::tree::LeafKind;
use dtpo_train::algo::dtpo::{IterationMetrics, Trainer};
use dtpo_train::config::{Algo, Preset};
use dtpo_train::sim::plant::EnvPlant;
use dtpo_train::sim::rollout;
use dtpo_train::sim::rollout::final_start_states;
use dtpo_train::store::run;
use planar_arm_example::arm::PlanarArm;

#[test]
fn a_short_run_learns_a_two_torque_tree_that_beats_zero_torque() {
    let mut config = dtpo_train::sim::registry::config_for(PlanarArm::ID, Preset::Default, Algo::DtpoC);
    (config.simulation_steps, config.max_iterations, config.max_leaf_nodes) = (2000, 6, 8);
    (config.eval_interval, config.eval_episodes, config.evaluation_rollouts) = (2, 5, 20);
    let dir = tempfile::tempdir().unwrap();
    let trainer = run::start_with_plant(config.clone(), EnvPlant::boxed(PlanarArm::default()), dir.path()).unwrap();
    let mut iterations = Vec::new();
    let summary = run::run_to_end(trainer, dir.path(), &mut |_: &Trainer, m: &IterationMetrics| {
        iterations.push(m.iteration)
    })
    .unwrap();
    assert_eq!(iterations, (0..6).collect::<Vec<_>>());

    let doc = read_tree_json(
        &std::fs::read(dir.path().join(run::TREE)).unwrap(),
        ReadOptions { strict: true },
    )
    .unwrap();
    assert_eq!(doc.env, PlanarArm::ID);
    assert_eq!(doc.tree.kind(), LeafKind::Continuous { dim: 2 });
    assert!(matches!(doc.action, TreeActions::Continuous { ref low, .. } if low.len() == 2));
    assert!((2..=8).contains(&doc.tree.n_leaves()), "{} leaves", doc.tree.n_leaves());

    // Zero torque on the final evaluation's start states: what the initial tree (μ = 0) does.
    let plant = EnvPlant::new(PlanarArm::default());
    let starts = final_start_states(&plant, config.seed, summary.episodes);
    let zero = rollout::evaluate_with(&plant, &starts, config.gamma, |_, a| a.fill(0.0)).mean_return();
    // Training is deterministic for a seed: measured −139.1 against −186.9. The margin is under
    // half of that gain, so that only a real regression fails.
    assert!(
        summary.mean_return > zero + 20.0,
        "tree {} vs zero torque {zero}",
        summary.mean_return
    );
    eprintln!("tree {:.3}, zero torque {zero:.3}", summary.mean_return);
}
