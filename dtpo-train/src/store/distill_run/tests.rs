//! A distillation run on disk: a bad teacher is refused with one line, and a run stopped after
//! an iteration's checkpoint resumes to the same tree as an uninterrupted one.

use super::*;
use crate::algo::distill::Weighting;

/// A tiny CartPole PPO teacher (two iterations of `ppo.py`'s 4 × 128 steps) in `dir`.
fn teacher(dir: &Path) {
    let plant = registry::make("CartPole-v1").unwrap();
    let mut c = BaselineConfig::for_plant(Variant::Ppo, plant.as_ref()).unwrap();
    c.total_timesteps = 1024;
    let t = crate::store::baseline_run::start(c, dir).unwrap();
    crate::store::baseline_run::run_to_end_every(t, dir, 3, 2, &mut |_, _| {}).unwrap();
}

fn config() -> DistillConfig {
    DistillConfig {
        iterations: 3,
        steps_per_iteration: 600,
        max_leaf_nodes: 4,
        max_samples: 1000,
        weighting: Weighting::Viper,
        eval_episodes: 3,
        evaluation_rollouts: 5,
        refine_budget: 20,
        ..DistillConfig::new("CartPole-v1")
    }
}

fn files(dir: &Path) -> (String, String, String) {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&read(SUMMARY)).unwrap();
    (read(TREE), read(METRICS), summary["mean_return"].to_string())
}

#[test]
fn a_stopped_distillation_resumes_to_the_same_tree() {
    let root = tempfile::tempdir().unwrap();
    let tdir = root.path().join("teacher");
    teacher(&tdir);
    let whole = root.path().join("whole");
    let run = start(config(), Some(tdir.clone()), &whole).unwrap();
    run_to_end_or_stop(run, &whole, &mut |_| {}, &StopFlag::new()).unwrap();

    let parts = root.path().join("parts");
    let run = start(config(), Some(tdir), &parts).unwrap();
    let stop = StopFlag::new();
    stop.stop(15);
    let err = run_to_end_or_stop(run, &parts, &mut |_| {}, &stop).unwrap_err();
    assert!(err.downcast_ref::<Stopped>().is_some(), "{err:#}");
    // A row written after the checkpoint (a kill between the two) is dropped on resume.
    let mut m = std::fs::OpenOptions::new()
        .append(true)
        .open(parts.join(METRICS))
        .unwrap();
    writeln!(m, "1,0,0,0,").unwrap();
    drop(m);
    let run = resume(&parts).unwrap();
    assert_eq!(run.distiller.iteration(), 1);
    run_to_end_or_stop(run, &parts, &mut |_| {}, &StopFlag::new()).unwrap();
    let (a, b) = (files(&whole), files(&parts));
    // tree.json names the teacher's directory, the same for both.
    assert_eq!(a, b);
}

#[test]
fn a_teacher_trained_first_is_evaluated_like_the_tree() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    let c = DistillConfig {
        iterations: 1,
        refine_budget: 0,
        teacher_timesteps: Some(1024),
        ..config()
    };
    let run = start(c, None, &dir).unwrap();
    let summary = run_to_end_or_stop(run, &dir, &mut |_| {}, &StopFlag::new()).unwrap();
    let read = |p: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let teacher = read(&dir.join(TEACHER).join(SUMMARY));
    let tree = read(&dir.join(SUMMARY));
    assert_eq!(teacher["episodes"], 5);
    assert_eq!(teacher["episodes"], tree["episodes"]);
    assert_eq!(summary["teacher"]["mean_return"], teacher["mean_return"]);
}

#[test]
fn a_bad_teacher_is_refused_with_one_line_naming_it() {
    let root = tempfile::tempdir().unwrap();
    let missing = root.path().join("nowhere");
    let e = load_teacher(&missing, "CartPole-v1").unwrap_err().to_string();
    assert!(
        e.contains("nowhere") && e.contains("no such directory") && !e.contains('\n'),
        "{e}"
    );

    let empty = root.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = load_teacher(&empty, "CartPole-v1").unwrap_err().to_string();
    assert!(e.contains("not an RPO/PPO run directory") && !e.contains('\n'), "{e}");

    let tdir = root.path().join("teacher");
    teacher(&tdir);
    let e = load_teacher(&tdir, "Acrobot-v1").unwrap_err().to_string();
    assert!(
        e.contains("trained on CartPole-v1, not on Acrobot-v1") && !e.contains('\n'),
        "{e}"
    );
    let out = root.path().join("out");
    let mut c = config();
    c.env_id = "Acrobot-v1".into();
    assert!(start(c, Some(tdir.clone()), &out).is_err());
    assert!(!out.exists(), "nothing is written for a bad teacher");

    let cp = tdir.join(crate::store::layout::BASELINE_CHECKPOINT);
    let bytes = std::fs::read(&cp).unwrap();
    std::fs::write(&cp, &bytes[..bytes.len() / 2]).unwrap();
    let e = load_teacher(&tdir, "CartPole-v1").unwrap_err().to_string();
    assert!(
        e.starts_with(&format!("teacher {}", tdir.display())) && !e.contains('\n'),
        "{e}"
    );
}

/// MountainCar's "push the way it moves" as a tree.json in `path`.
fn tree_teacher(path: &Path) {
    let plant = registry::make("MountainCar-v0").unwrap();
    let policy = crate::algo::distill::rollout::tests::follow_velocity();
    let doc = document(plant.as_ref(), &policy, None, &[], serde_json::Map::new());
    std::fs::write(path, doc.to_json()).unwrap();
}

fn mountain_car_config() -> DistillConfig {
    DistillConfig {
        env_id: "MountainCar-v0".into(),
        max_leaf_nodes: 4,
        ..config()
    }
}

#[test]
fn a_tree_teacher_is_copied_into_the_run_and_resumes_from_the_copy() {
    let root = tempfile::tempdir().unwrap();
    let teacher = root.path().join("velocity.json");
    tree_teacher(&teacher);
    let whole = root.path().join("whole");
    let run = start(mountain_car_config(), Some(teacher.clone()), &whole).unwrap();
    let summary = run_to_end_or_stop(run, &whole, &mut |_| {}, &StopFlag::new()).unwrap();
    assert_eq!(summary["teacher"]["algo"], "rollout");
    assert_eq!(
        std::fs::read(whole.join(TEACHER_TREE)).unwrap(),
        std::fs::read(&teacher).unwrap()
    );

    let parts = root.path().join("parts");
    let run = start(mountain_car_config(), Some(teacher.clone()), &parts).unwrap();
    let stop = StopFlag::new();
    stop.stop(15);
    assert!(run_to_end_or_stop(run, &parts, &mut |_| {}, &stop).is_err());
    // The original may go away: the run reads its own copy.
    std::fs::remove_file(&teacher).unwrap();
    let run = resume(&parts).unwrap();
    run_to_end_or_stop(run, &parts, &mut |_| {}, &StopFlag::new()).unwrap();
    assert_eq!(files(&whole), files(&parts));
}

#[test]
fn a_tree_teacher_for_another_plant_or_continuous_actions_is_refused() {
    let root = tempfile::tempdir().unwrap();
    let teacher = root.path().join("velocity.json");
    tree_teacher(&teacher);
    let out = root.path().join("out");
    // A MountainCar tree cannot teach CartPole.
    let e = start(config(), Some(teacher.clone()), &out).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("a tree for MountainCar-v0, not for CartPole-v1") && !e.contains('\n'),
        "{e}"
    );
    assert!(!out.exists(), "nothing is written for a bad teacher");

    // A tree on a plant with a box of actions has no actions to compare.
    let plant = registry::make("MountainCarContinuous-v0").unwrap();
    let policy = crate::sim::policy::Policy::initial_continuous(2, vec![-1.0], vec![1.0]);
    let doc = document(plant.as_ref(), &policy, None, &[], serde_json::Map::new());
    let continuous = root.path().join("continuous.json");
    std::fs::write(&continuous, doc.to_json()).unwrap();
    let c = DistillConfig {
        env_id: "MountainCarContinuous-v0".into(),
        ..config()
    };
    let e = format!("{:#}", start(c, Some(continuous), &out).unwrap_err());
    assert!(e.contains("discrete actions") && !e.contains('\n'), "{e}");

    // A truncated tree.json names the file.
    let bytes = std::fs::read(&teacher).unwrap();
    std::fs::write(&teacher, &bytes[..bytes.len() / 2]).unwrap();
    let e = format!(
        "{:#}",
        start(mountain_car_config(), Some(teacher.clone()), &out).unwrap_err()
    );
    assert!(e.contains("velocity.json") && !e.contains('\n'), "{e}");
    assert!(!out.exists());
}

#[test]
fn a_teacher_trained_first_with_the_zoo_preset_normalizes_with_shared_statistics_and_teaches() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("zoo");
    let c = DistillConfig {
        iterations: 2,
        steps_per_iteration: 500,
        max_leaf_nodes: 4,
        max_samples: 1000,
        eval_episodes: 2,
        evaluation_rollouts: 3,
        // Two of the zoo's 16 × 256-step iterations.
        teacher_timesteps: Some(2 * 16 * 256),
        ..DistillConfig::new("Acrobot-v1")
    };
    let run = start_with_preset(c.clone(), None, BaselinePreset::Zoo, &dir).unwrap();
    assert_eq!(run.teacher_preset, BaselinePreset::Zoo);
    let cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join(CONFIG)).unwrap()).unwrap();
    assert_eq!(cfg["teacher_preset"], "zoo");
    drop(run);
    // The preset is read back from config.json by a resumed run.
    let run = resume(&dir).unwrap();
    assert_eq!(run.teacher_preset, BaselinePreset::Zoo);
    run_to_end_or_stop(run, &dir, &mut |_| {}, &StopFlag::new()).unwrap();
    let tdir = dir.join(TEACHER);
    let tcfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(tdir.join(CONFIG)).unwrap()).unwrap();
    assert_eq!(
        (tcfg["normalize"].as_str(), tcfg["num_envs"].as_u64()),
        (Some("shared"), Some(16))
    );
    let teacher = load_teacher(&tdir, "Acrobot-v1").unwrap();
    assert!(teacher.obs_normalizer().is_some());
    assert!(dir.join(TREE).is_file());

    // A plant the zoo has no settings for here is refused before anything is written.
    let none = root.path().join("none");
    let e = start_with_preset(config(), None, BaselinePreset::Zoo, &none)
        .map(|_| ())
        .unwrap_err();
    assert!(format!("{e:#}").contains("no rl-baselines3-zoo settings"), "{e:#}");
    assert!(!none.join(CONFIG).exists());
}
