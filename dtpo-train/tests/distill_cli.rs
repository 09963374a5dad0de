//! `train --algo viper` through the binary: a bad `--teacher` (missing, another plant's, a
//! truncated checkpoint) exits 2 with one line, and a run killed with SIGKILL mid-distillation
//! resumes to the same tree as an uninterrupted one.

mod common;

use common::{dtpo_train, refused, stderr};
use std::path::Path;
use std::process::{Command, Stdio};

/// A tiny CartPole PPO teacher (two iterations of `ppo.py`'s 4 × 128 steps).
fn teacher(dir: &Path) {
    let out = dtpo_train(&[
        "train",
        "--env",
        "CartPole-v1",
        "--algo",
        "ppo",
        "--total-timesteps",
        "1024",
        "--eval-interval",
        "2",
        "--evaluation-rollouts",
        "3",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
}

fn distill_args<'a>(env: &'a str, teacher: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--env",
        env,
        "--algo",
        "viper",
        "--teacher",
        teacher,
        "--out",
        out,
        "--max-iterations",
        "5",
        "--simulation-steps",
        "4000",
        "--max-leaf-nodes",
        "4",
        "--eval-episodes",
        "3",
        "--evaluation-rollouts",
        "5",
        "--quiet",
    ]
}

#[test]
fn a_bad_teacher_exits_2_with_one_line() {
    let root = tempfile::tempdir().unwrap();
    let p = |s: &str| root.path().join(s).to_str().unwrap().to_owned();
    let (t, out) = (p("teacher"), p("out"));
    refused(
        &dtpo_train(&distill_args("CartPole-v1", &p("nowhere"), &out)),
        &["nowhere", "no such directory"],
    );
    teacher(Path::new(&t));
    refused(
        &dtpo_train(&distill_args("Acrobot-v1", &t, &out)),
        &["teacher", "trained on CartPole-v1, not on Acrobot-v1"],
    );
    let cp = Path::new(&t).join("rpo-checkpoint.bin");
    let bytes = std::fs::read(&cp).unwrap();
    std::fs::write(&cp, &bytes[..bytes.len() / 3]).unwrap();
    refused(
        &dtpo_train(&distill_args("CartPole-v1", &t, &out)),
        &["teacher", "rpo-checkpoint.bin"],
    );
    assert!(!Path::new(&out).exists());
}

#[test]
fn a_distillation_killed_mid_run_resumes_to_the_same_tree() {
    let root = tempfile::tempdir().unwrap();
    let p = |s: &str| root.path().join(s).to_str().unwrap().to_owned();
    let t = p("teacher");
    teacher(Path::new(&t));
    let whole = p("whole");
    let out = dtpo_train(&distill_args("CartPole-v1", &t, &whole));
    assert!(out.status.success(), "{}", stderr(&out));

    let killed = p("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(distill_args("CartPole-v1", &t, &killed))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Killed once an iteration's row is on disk.
    let metrics = Path::new(&killed).join("metrics.csv");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::read_to_string(&metrics).map_or(0, |m| m.lines().count()) < 3 && std::time::Instant::now() < deadline
    {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let status = Command::new("kill")
        .args(["-9", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let _ = child.wait();
    assert!(
        !Path::new(&killed).join("summary.json").exists(),
        "killed after the run ended"
    );
    let out = dtpo_train(&["train", "--resume", &killed, "--quiet"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let tree = |d: &str| std::fs::read_to_string(Path::new(d).join("tree.json")).unwrap();
    assert_eq!(tree(&whole), tree(&killed));
}
