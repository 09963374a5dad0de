use super::*;
use crate::sim::plant::EnvPlant;
use dtpo_core::env::{CartPole, MountainCarContinuous};
use dtpo_core::tree::Node;

/// CartPole's teacher, itself a 3-leaf tree: push right when the pole turns right, or leans
/// right by more than 0.02 rad.
fn cartpole_teacher() -> Policy {
    let nodes = vec![
        Node::Split {
            feature: 3,
            threshold: 0.0,
            left: 1,
            right: 4,
        },
        Node::Split {
            feature: 2,
            threshold: 0.02,
            left: 2,
            right: 3,
        },
        Node::Leaf { leaf: 0 },
        Node::Leaf { leaf: 1 },
        Node::Leaf { leaf: 2 },
    ];
    let tree = OwnedTree::new(
        4,
        dtpo_core::tree::LeafKind::Discrete { n_actions: 2 },
        nodes,
        vec![0.9, 0.1, 0.1, 0.9, 0.1, 0.9],
    )
    .unwrap();
    Policy::Discrete {
        tree,
        commands: vec![vec![0.0], vec![1.0]],
    }
}

fn config(env: &str, weighting: Weighting) -> DistillConfig {
    DistillConfig {
        iterations: 4,
        steps_per_iteration: 1500,
        max_leaf_nodes: 4,
        max_samples: 3000,
        weighting,
        eval_episodes: 3,
        evaluation_rollouts: 5,
        seed: 5,
        ..DistillConfig::new(env)
    }
}

fn run(d: &mut Distiller, teacher: &Policy) -> Vec<DistillMetrics> {
    let mut t = |o: &[f32], a: &mut [f32]| teacher.deterministic_action(o, a);
    std::iter::from_fn(|| d.step(&mut t)).collect()
}

/// Share of the aggregated rows where `policy` acts as `teacher`.
fn agreement_on_data(d: &Distiller, policy: &Policy, teacher: &Policy) -> f64 {
    let cp = d.checkpoint();
    let obs_dim = d.plant().obs_dim();
    let (mut a, mut b) = (vec![0.0f32; 1], vec![0.0f32; 1]);
    let n = cp.weights.len();
    let same = (0..n)
        .filter(|&r| {
            let o = &cp.obs[r * obs_dim..(r + 1) * obs_dim];
            policy.deterministic_action(o, &mut a);
            teacher.deterministic_action(o, &mut b);
            (a[0] - b[0]).abs() <= 0.02
        })
        .count();
    same as f64 / n as f64
}

#[test]
fn distillation_reproduces_a_tree_teachers_actions_on_its_visited_states() {
    let teacher = cartpole_teacher();
    for weighting in [Weighting::Dagger, Weighting::Viper] {
        let mut d = Distiller::new(config("CartPole-v1", weighting), EnvPlant::boxed(CartPole::default())).unwrap();
        let metrics = run(&mut d, &teacher);
        assert_eq!(metrics.len(), 4);
        assert!(metrics.iter().all(|m| m.agreement > 0.99), "{metrics:?}");
        let (best, _, score, _) = d.best().unwrap();
        assert!(agreement_on_data(&d, &best, &teacher) > 0.995);
        let teacher_score = evaluate(d.plant(), &teacher, None, d.selection(), 0.99).mean_return();
        assert!(
            score >= teacher_score - 1.0,
            "{score} against the teacher's {teacher_score}"
        );
    }
}

#[test]
fn distillation_reproduces_a_continuous_teacher() {
    // Bang-bang on the velocity: the classic MountainCarContinuous rule.
    let tree = OwnedTree::new(
        2,
        dtpo_core::tree::LeafKind::Continuous { dim: 1 },
        vec![
            Node::Split {
                feature: 1,
                threshold: 0.0,
                left: 1,
                right: 2,
            },
            Node::Leaf { leaf: 0 },
            Node::Leaf { leaf: 1 },
        ],
        vec![-1.0, 0.1, 1.0, 0.1],
    )
    .unwrap();
    let teacher = Policy::Continuous {
        tree,
        low: vec![-1.0],
        high: vec![1.0],
    };
    let plant = EnvPlant::boxed(MountainCarContinuous::default());
    let mut d = Distiller::new(config("MountainCarContinuous-v0", Weighting::Viper), plant).unwrap();
    run(&mut d, &teacher);
    let (best, ..) = d.best().unwrap();
    assert!(agreement_on_data(&d, &best, &teacher) > 0.99);
}

#[test]
fn distillation_is_deterministic_and_resumes_to_the_same_tree() {
    let teacher = cartpole_teacher();
    let cfg = config("CartPole-v1", Weighting::Viper);
    let mut whole = Distiller::new(cfg.clone(), EnvPlant::boxed(CartPole::default())).unwrap();
    run(&mut whole, &teacher);
    let mut again = Distiller::new(cfg.clone(), EnvPlant::boxed(CartPole::default())).unwrap();
    run(&mut again, &teacher);
    assert_eq!(whole.checkpoint(), again.checkpoint());
    // Stopped after two iterations, through the checkpoint's bytes, then continued.
    let mut first = Distiller::new(cfg, EnvPlant::boxed(CartPole::default())).unwrap();
    let mut t = |o: &[f32], a: &mut [f32]| teacher.deterministic_action(o, a);
    first.step(&mut t);
    first.step(&mut t);
    let bytes = postcard::to_allocvec(first.checkpoint()).unwrap();
    drop(first);
    let cp: DistillCheckpoint = postcard::from_bytes(&bytes).unwrap();
    let mut resumed = Distiller::from_checkpoint(cp, EnvPlant::boxed(CartPole::default())).unwrap();
    run(&mut resumed, &teacher);
    assert_eq!(resumed.checkpoint(), whole.checkpoint());
}

#[test]
fn a_checkpoint_for_another_plant_or_with_bad_sizes_is_an_error() {
    let cfg = config("CartPole-v1", Weighting::Viper);
    assert!(Distiller::new(cfg.clone(), EnvPlant::boxed(MountainCarContinuous::default())).is_err());
    let mut cp = Distiller::new(cfg, EnvPlant::boxed(CartPole::default()))
        .unwrap()
        .checkpoint()
        .clone();
    cp.obs.push(1.0);
    let e = Distiller::from_checkpoint(cp, EnvPlant::boxed(CartPole::default())).unwrap_err();
    assert!(e.to_string().contains("sizes"), "{e}");
}

#[test]
fn a_box_plant_is_taught_by_rpo_unless_its_ppo_has_a_tuned_preset() {
    use crate::algo::baselines::Variant;
    let bx = ActionSpace::Box {
        low: vec![-1.0; 2],
        high: vec![1.0; 2],
    };
    let algo = |id: &str, a: &ActionSpace<Vec<f32>>| DistillConfig::for_actions(id, a).teacher_algo;
    assert_eq!(algo("Pendulum-v1", &bx), Variant::Rpo);
    assert_eq!(algo("MountainCarContinuous-v0", &bx), Variant::Rpo);
    // The zoo's PPO on the continuous lander (measured better than RPO as a teacher).
    assert_eq!(algo("gym:LunarLanderContinuous-v3", &bx), Variant::Ppo);
    assert_eq!(algo("CartPole-v1", &ActionSpace::Discrete(2)), Variant::Ppo);
}

/// A teacher that normalizes its observations weighs a state by the logit gap at what its
/// networks see there, the normalized observation, as it acts on it.
#[test]
fn a_normalizing_teachers_weight_is_its_logit_gap_at_the_normalized_observation() {
    use crate::algo::baselines::config::{BaselineConfig, BaselinePreset, Normalize, Variant};
    let mut c = BaselineConfig::for_id_preset(
        Variant::Ppo,
        "Acrobot-v1",
        &ActionSpace::Discrete(3),
        BaselinePreset::Zoo,
    )
    .unwrap();
    assert_eq!(c.normalize, Normalize::Shared);
    c.num_envs = 2;
    c.num_steps = 64;
    c.total_timesteps = 2 * 2 * 64;
    let mut trainer = BaselineTrainer::new(c).unwrap();
    while trainer.step().is_some() {}
    let norm = trainer.obs_normalizer().expect("the zoo's Acrobot normalizes");
    let raw = [0.9f32, 0.4, -0.3, 0.95, 2.0, -4.0];
    let mut seen = [0.0f32; 6];
    norm.apply(&raw, &mut seen);
    assert!(
        raw.iter().zip(&seen).any(|(r, s)| (r - s).abs() > 1e-3),
        "statistics moved"
    );
    let gap = |x: &[f32]| {
        let mut logits = [0.0f32; 3];
        trainer
            .agent()
            .actor_outputs(x, &mut logits, &mut crate::learn::mlp::MlpScratch::new());
        let (max, min) = logits
            .iter()
            .fold((f32::NEG_INFINITY, f32::INFINITY), |(a, b), &l| (a.max(l), b.min(l)));
        f64::from(max) - f64::from(min)
    };
    let w = BaselineTeacher::new(&trainer).weight(&raw);
    assert_eq!(w.to_bits(), gap(&seen).to_bits());
    assert_ne!(w.to_bits(), gap(&raw).to_bits());
}
