//! The binary refuses bad input with exit code 2 and one line naming the file and what is wrong:
//! damaged or foreign checkpoints on `--resume`, trees made for another plant on `eval`, and
//! what `fly` cannot fly.

mod common;

use common::{dtpo_train, refused, stderr};
use dtpo_train::algo::dtpo::Checkpoint;
use dtpo_train::store::checkpoint_file;
use std::path::{Path, PathBuf};
use std::process::Output;

/// A two-iteration DTPO run in `dir` (`--route dtpo`: no refinement after it), evaluated every
/// iteration so that it has a best tree.
fn tiny_run(dir: &Path, extra: &[&str]) {
    let out_dir = dir.to_str().unwrap();
    let mut args = vec![
        "train",
        "--route",
        "dtpo",
        "--out",
        out_dir,
        "--max-iterations",
        "2",
        "--simulation-steps",
        "200",
        "--max-leaf-nodes",
        "4",
        "--eval-interval",
        "1",
        "--eval-episodes",
        "2",
        "--evaluation-rollouts",
        "2",
        "--polish-episodes",
        "0",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let out = dtpo_train(&args);
    assert!(out.status.success(), "{}", stderr(&out));
}

fn checkpoint_path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.bin")
}

fn read_checkpoint(dir: &Path) -> Checkpoint {
    let path = checkpoint_path(dir);
    checkpoint_file::decode(&std::fs::read(&path).unwrap(), &path).unwrap()
}

fn write_checkpoint(dir: &Path, cp: &Checkpoint) {
    std::fs::write(checkpoint_path(dir), checkpoint_file::encode(cp).unwrap()).unwrap();
}

fn resume(dir: &Path) -> Output {
    dtpo_train(&["train", "--resume", dir.to_str().unwrap(), "--quiet"])
}

/// Edits the run's checkpoint with `edit`, then expects `--resume` to refuse it naming `needles`,
/// and to leave the checkpoint as it found it.
fn refused_after(dir: &Path, edit: impl FnOnce(&mut Checkpoint), needles: &[&str]) {
    let good = std::fs::read(checkpoint_path(dir)).unwrap();
    let mut cp = read_checkpoint(dir);
    edit(&mut cp);
    write_checkpoint(dir, &cp);
    let damaged = std::fs::read(checkpoint_path(dir)).unwrap();
    refused(&resume(dir), needles);
    assert_eq!(
        std::fs::read(checkpoint_path(dir)).unwrap(),
        damaged,
        "a refused resume writes nothing"
    );
    std::fs::write(checkpoint_path(dir), good).unwrap();
}

#[test]
fn resume_refuses_checkpoints_whose_parts_do_not_fit_the_config() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    tiny_run(&dir, &[]);
    assert!(
        read_checkpoint(&dir).best.is_some(),
        "the run evaluated, so it has a best tree"
    );

    refused_after(
        &dir,
        |cp| cp.value_sizes = vec![3, 32, 32, 1],
        &["checkpoint.bin", "value network", "[3, 32, 32, 1]", "[3, 64, 64, 1]"],
    );
    refused_after(
        &dir,
        |cp| {
            cp.value_params.pop();
        },
        &["checkpoint.bin", "value network", "parameters"],
    );
    refused_after(
        &dir,
        |cp| {
            cp.value_adam = dtpo_train::learn::mlp::Adam::new(7, 1e-3, 1e-8, dtpo_train::learn::mlp::AdamVariant::Optax)
        },
        &["checkpoint.bin", "value optimizer", "7 parameters"],
    );
    refused_after(&dir, |cp| cp.slots.clear(), &["checkpoint.bin", "0 environment slots"]);
    refused_after(
        &dir,
        |cp| cp.slots[0].state.elapsed = 201,
        &["checkpoint.bin", "environment slot 0"],
    );
    refused_after(
        &dir,
        |cp| cp.tree.params.push(0.5),
        &["checkpoint.bin", "checkpoint tree"],
    );
    refused_after(
        &dir,
        |cp| {
            let best = cp.best.as_mut().unwrap();
            let last = best.tree.nodes.len() as u32;
            if let Some(dtpo_core::tree::Node::Split { right, .. }) = best.tree.nodes.first_mut() {
                *right = last; // out of range
            } else {
                panic!("the best tree of this run has a split at the root");
            }
        },
        &["checkpoint.bin", "checkpoint best tree"],
    );
    refused_after(
        &dir,
        |cp| {
            cp.best.as_mut().unwrap().tree.samples.push(1);
        },
        &["checkpoint.bin", "checkpoint best tree", "sample counts"],
    );

    // And the untouched checkpoint still resumes (a finished run: it only re-writes its tree).
    let out = resume(&dir);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn resume_refuses_a_truncated_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    tiny_run(&dir, &[]);
    let bytes = std::fs::read(checkpoint_path(&dir)).unwrap();
    for keep in [bytes.len() / 2, 9, 0] {
        std::fs::write(checkpoint_path(&dir), &bytes[..keep]).unwrap();
        refused(&resume(&dir), &["checkpoint.bin"]);
    }
}

#[test]
fn resume_refuses_a_checkpoint_from_another_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    tiny_run(&a, &[]);
    tiny_run(&b, &["--seed", "2"]);
    std::fs::copy(checkpoint_path(&b), checkpoint_path(&a)).unwrap();
    refused(
        &resume(&a),
        &[
            "checkpoint.bin",
            "another run's configuration",
            "\"seed\"",
            "config.json",
        ],
    );
}

/// The checked-in firmware tree with `edit` applied to its JSON.
fn firmware_tree_with(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware-example/tree.json");
    let mut doc: serde_json::Value = serde_json::from_slice(&std::fs::read(source).unwrap()).unwrap();
    edit(&mut doc);
    let path = dir.join("tree.json");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    path
}

#[test]
fn eval_refuses_a_tree_made_for_another_plant() {
    let tmp = tempfile::tempdir().unwrap();
    let eval = |path: &Path| dtpo_train(&["eval", path.to_str().unwrap(), "--episodes", "2"]);

    // Reads three floats and commands one, like a Pendulum tree, but says it is for CartPole:
    // flown on CartPole it would read the wrong observations.
    let other_env = firmware_tree_with(tmp.path(), |doc| doc["env"] = "CartPole-v1".into());
    refused(
        &eval(&other_env),
        &["tree.json", "field \"features\"", "CartPole-v1", "cart_position"],
    );

    // A plant nobody registered.
    let unknown = firmware_tree_with(tmp.path(), |doc| doc["env"] = "CartPoleSwingup-v0".into());
    refused(
        &eval(&unknown),
        &["tree.json", "field \"env\"", "unknown environment", "CartPole-v1"],
    );

    // CartPole's own names, but a continuous torque: not CartPole's action space.
    let other_actions = firmware_tree_with(tmp.path(), |doc| {
        doc["env"] = "CartPole-v1".into();
        doc["features"] = serde_json::json!(["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"]);
    });
    refused(&eval(&other_actions), &["tree.json", "field \"action\"", "Discrete(2)"]);

    let other_features = firmware_tree_with(tmp.path(), |doc| {
        doc["features"] = serde_json::json!(["x", "x_dot", "theta"]);
    });
    refused(&eval(&other_features), &["tree.json", "field \"features\"", "x_dot"]);

    let pendulum = firmware_tree_with(tmp.path(), |_| {});
    let out = eval(&pendulum);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn fly_refuses_what_it_cannot_fly_in_one_line() {
    let tree = Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware-example/tree.json");
    let tree = tree.to_str().unwrap();
    // A tree names its plant; --env cannot contradict it.
    let out = dtpo_train(&[
        "fly",
        "--firmware",
        "/nonexistent",
        "--tree",
        tree,
        "--env",
        "Acrobot-v1",
    ]);
    refused(&out, &["tree.json", "a tree for Pendulum-v1", "--env Acrobot-v1"]);
    // A plant nobody registered.
    let out = dtpo_train(&["fly", "--firmware", "/nonexistent", "--env", "CartPoleSwingup-v0"]);
    refused(&out, &["unknown environment", "CartPoleSwingup-v0"]);
    // A registered plant whose firmware cannot be started.
    let out = dtpo_train(&["fly", "--firmware", "/nonexistent", "--env", "CartPole-v1"]);
    refused(&out, &["/nonexistent", "cannot start the firmware"]);
}

#[test]
fn the_old_spellings_of_merged_flags_still_set_the_same_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let config = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("config.json")).unwrap()).unwrap()
    };
    let (new, old) = (tmp.path().join("new"), tmp.path().join("old"));
    tiny_run(
        &new,
        &[
            "--ppo-epsilon",
            "0.3",
            "--normalize-advantage",
            "false",
            "--anneal-lr",
            "--grad-clip-norm",
            "50",
        ],
    );
    tiny_run(
        &old,
        &[
            "--clip-coef",
            "0.3",
            "--norm-adv",
            "false",
            "--anneal",
            "true",
            "--max-grad-norm",
            "50",
        ],
    );
    let (new, old) = (config(&new), config(&old));
    assert_eq!(new, old);
    assert_eq!(
        (
            &new["ppo_epsilon"],
            &new["normalize_advantage"],
            &new["anneal_lr"],
            &new["grad_clip_norm"]
        ),
        (
            &serde_json::json!(0.3),
            &serde_json::json!(false),
            &serde_json::json!(true),
            &serde_json::json!(50.0)
        )
    );
}

#[test]
fn a_config_error_names_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("x");
    let out = dtpo_train(&["train", "--out", dir.to_str().unwrap(), "--num-envs", "3"]);
    refused(&out, &["--simulation-steps must be a multiple of --num-envs"]);
}
