//! `dtpo-train train --algo rpo|ppo` from the command line: a short run and its resume, and the
//! refusals (exit code 2, one line naming what is wrong) of a configuration the plant cannot run
//! and of a checkpoint that does not fit the plant.

mod common;

use common::{dtpo_train, refused, stderr};
use dtpo_train::algo::baselines::BaselineCheckpoint;
use dtpo_train::store::baseline_run::CHECKPOINT;
use dtpo_train::store::checkpoint_file;
use std::path::Path;

/// Two 2048-step RPO iterations on Pendulum in `dir`.
fn tiny_rpo_run(dir: &Path) -> serde_json::Value {
    let out = dtpo_train(&[
        "train",
        "--algo",
        "rpo",
        "--total-timesteps",
        "4096",
        "--evaluation-rollouts",
        "3",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn an_rpo_run_reports_its_plant_and_target_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rpo");
    let summary = tiny_rpo_run(&dir);
    assert_eq!(summary["algo"], "rpo");
    assert_eq!(summary["env"], "Pendulum-v1");
    assert_eq!(summary["target_return"], -200.0);
    assert_eq!(summary["iterations"], 2);
    // The first reach has one key on every plant, Pendulum's −200 included.
    assert!(summary.get("first_reach_target").is_some() && summary.get("first_reach_minus_200").is_none());
    // A finished run resumes to the same summary (nothing left to train). The final evaluation's
    // size is a flag, not part of the run's config, so it is given again.
    let out = dtpo_train(&[
        "train",
        "--resume",
        dir.to_str().unwrap(),
        "--evaluation-rollouts",
        "3",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let again: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(again["mean_return"], summary["mean_return"]);
}

#[test]
fn a_checkpoint_that_does_not_fit_the_plant_is_refused_naming_the_part() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rpo");
    tiny_rpo_run(&dir);
    let path = dir.join(CHECKPOINT);
    let mut cp: BaselineCheckpoint = checkpoint_file::decode(&std::fs::read(&path).unwrap(), &path).unwrap();
    cp.logstd.push(0.0);
    std::fs::write(&path, checkpoint_file::encode(&cp).unwrap()).unwrap();
    let out = dtpo_train(&["train", "--resume", dir.to_str().unwrap(), "--quiet"]);
    refused(&out, &[dir.to_str().unwrap(), "checkpoint log-std: 2 parameters"]);

    cp.logstd.pop();
    cp.envs[0].state.state.truncate(3);
    std::fs::write(&path, checkpoint_file::encode(&cp).unwrap()).unwrap();
    let out = dtpo_train(&["train", "--resume", dir.to_str().unwrap(), "--quiet"]);
    refused(&out, &["environment 0: checkpoint plant state"]);
}

#[test]
fn configurations_the_plant_cannot_run_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("x");
    let out = dtpo_train(&[
        "train",
        "--algo",
        "ppo",
        "--num-envs",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    refused(&out, &["--num-envs 2", "Pendulum-v1"]);
    let out = dtpo_train(&[
        "train",
        "--algo",
        "ppo",
        "--env",
        "Nope-v0",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    refused(&out, &["unknown environment \"Nope-v0\""]);
    let out = dtpo_train(&[
        "train",
        "--algo",
        "ppo",
        "--env",
        "CartPole-v1",
        "--teacher-preset",
        "zoo",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    refused(
        &out,
        &["--teacher-preset zoo", "no rl-baselines3-zoo settings", "CartPole-v1"],
    );
    assert!(!out_dir.exists(), "a refused run leaves nothing behind");
}

#[test]
fn a_box_plant_runs_several_environments_without_cleanrls_normalization_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("off");
    let run = |extra: &[&str]| {
        let mut args = vec!["train", "--quiet", "--evaluation-rollouts", "3"];
        args.extend_from_slice(extra);
        let out = dtpo_train(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let summary = run(&[
        "--algo",
        "ppo",
        "--num-envs",
        "2",
        "--normalize",
        "off",
        "--num-steps",
        "256",
        "--num-minibatches",
        "4",
        "--total-timesteps",
        "1024",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(summary["iterations"], 2);
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap();
    assert_eq!(
        (config["normalize"].as_str(), config["num_envs"].as_u64()),
        (Some("off"), Some(2))
    );
    let path = dir.join(CHECKPOINT);
    let cp = dtpo_train::store::baseline_run::decode_checkpoint(&std::fs::read(&path).unwrap(), &path).unwrap();
    assert!(cp.shared.is_none() && cp.envs.iter().all(|e| e.normalizers.is_none()));
    let again = run(&["--resume", dir.to_str().unwrap()]);
    assert_eq!(again["mean_return"], summary["mean_return"]);
}
