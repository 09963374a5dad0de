//! `train`'s routes on the command line (`--route`, the auto route of the table in
//! `dtpo_train::tools::route`): a chain trains then refines in one run directory, is
//! deterministic per seed, resumes between its stages to the same final tree, and a flag that
//! configures no stage of the route is refused naming it. Small plants and budgets: seconds.

mod common;

use common::{dtpo_train, refused, stderr};
use serde_json::Value;
use std::path::Path;

fn ok(out: &std::process::Output) -> Value {
    assert!(out.status.success(), "{}", stderr(out));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// MountainCarContinuous-v0, DTPO for 2 short iterations, then a refinement of 15 trees.
fn chain(dir: &Path, seed: &str) -> Value {
    chain_with(dir, seed, "15", &[])
}

/// [`chain`] with a refinement of `budget` trees and `extra` flags.
fn chain_with(dir: &Path, seed: &str, budget: &str, extra: &[&str]) -> Value {
    let dir = dir.to_str().unwrap();
    let args = [
        "train",
        "--env",
        "MountainCarContinuous-v0",
        "--route",
        "dtpo+refine",
        "--max-iterations",
        "2",
        "--simulation-steps",
        "2000",
        "--eval-interval",
        "1",
        "--eval-episodes",
        "3",
        "--evaluation-rollouts",
        "20",
        "--polish-episodes",
        "0",
        "--budget",
        budget,
        "--seed",
        seed,
        "--out",
        dir,
        "--quiet",
    ];
    ok(&dtpo_train(&[&args[..], extra].concat()))
}

/// What must not differ between two runs of the same route and seed.
fn final_tree(dir: &Path) -> (Value, Value, Value, f64) {
    let t = json(&dir.join("tree.json"));
    let s = json(&dir.join("summary.json"));
    (
        t["nodes"].clone(),
        t["training"]["final_evaluation"].clone(),
        t["training"]["refine"].clone(),
        s["mean_return"].as_f64().unwrap(),
    )
}

#[test]
fn a_chain_keeps_the_trained_tree_and_writes_the_refined_one_with_its_held_out_return() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let line = chain(&dir, "1");
    assert_eq!(line["route"], "dtpo+refine", "{line}");
    let config = json(&dir.join("config.json"));
    assert_eq!(config["route"]["name"], "dtpo+refine");
    assert_eq!(config["route"]["refine"]["budget"], 15);
    let (trained, refined) = (json(&dir.join("tree-trained.json")), json(&dir.join("tree.json")));
    let note = &refined["training"]["refine"];
    assert_eq!(note["source"], "tree-trained.json");
    assert_eq!(
        note["search_episodes"], 200,
        "the selection episodes of polish --thresholds"
    );
    let (before, after) = (
        note["search_return_before"].as_f64().unwrap(),
        note["search_return_after"].as_f64().unwrap(),
    );
    assert!(after >= before, "{note}");
    assert_eq!(line["selection_return_after"].as_f64(), Some(after));
    // The trained tree is DTPO's, unchanged, with its own final evaluation.
    assert!(trained["training"].get("refine").is_none());
    let trained_summary = json(&dir.join("summary-trained.json"));
    assert_eq!(
        trained["training"]["final_evaluation"]["mean_return"],
        trained_summary["mean_return"]
    );
    // summary.json and the printed line report the refined tree on the run's 20 held-out
    // episodes, as `eval` measures it.
    let summary = json(&dir.join("summary.json"));
    assert_eq!(summary["episodes"], 20);
    assert_eq!(
        summary["mean_return"],
        refined["training"]["final_evaluation"]["mean_return"]
    );
    assert_eq!(summary["mean_return"], line["mean_return"]);
    assert_eq!(summary["unpolished_mean_return"], trained_summary["mean_return"]);
    let tree = dir.join("tree.json");
    let eval = ok(&dtpo_train(&[
        "eval",
        tree.to_str().unwrap(),
        "--episodes",
        "20",
        "--seed",
        "1",
    ]));
    assert_eq!(eval["mean_return"], summary["mean_return"]);
}

#[test]
fn a_chain_is_deterministic_and_resumes_between_its_stages_to_the_same_final_tree() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (tmp.path().join("a"), tmp.path().join("b"), tmp.path().join("c"));
    chain(&a, "2");
    chain(&b, "2");
    let want = final_tree(&a);
    assert_eq!(final_tree(&b), want, "same seed, same final tree");
    let resume = |dir: &Path| ok(&dtpo_train(&["train", "--resume", dir.to_str().unwrap(), "--quiet"]));

    // Stopped right after the training stage: tree.json and summary.json are the trained run's.
    std::fs::copy(b.join("tree-trained.json"), b.join("tree.json")).unwrap();
    std::fs::rename(b.join("summary-trained.json"), b.join("summary.json")).unwrap();
    std::fs::remove_file(b.join("tree-trained.json")).unwrap();
    let line = resume(&b);
    assert_eq!(line["route"], "dtpo+refine");
    assert_eq!(final_tree(&b), want);

    // Stopped in the refinement: the trained tree kept, no final summary yet.
    chain(&c, "2");
    std::fs::copy(c.join("tree-trained.json"), c.join("tree.json")).unwrap();
    std::fs::remove_file(c.join("summary.json")).unwrap();
    resume(&c);
    assert_eq!(final_tree(&c), want);
    // A finished chain resumed refines again, to the same tree.
    resume(&c);
    assert_eq!(final_tree(&c), want);

    // Another seed, another tree.
    let d = tmp.path().join("d");
    chain(&d, "3");
    assert_ne!(final_tree(&d).1, want.1);
}

#[test]
fn the_auto_route_of_cartpole_distils_four_leaves_then_refines() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("cp");
    let line = ok(&dtpo_train(&[
        "train",
        "--env",
        "CartPole-v1",
        "--total-timesteps",
        "2048",
        "--max-iterations",
        "2",
        "--simulation-steps",
        "500",
        "--evaluation-rollouts",
        "20",
        "--budget",
        "20",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]));
    assert_eq!(line["route"], "viper+refine", "{line}");
    assert_eq!(json(&dir.join("config.json"))["route"]["name"], "viper+refine");
    let trained = json(&dir.join("tree-trained.json"));
    assert_eq!(trained["training"]["algorithm"], "viper");
    assert_eq!(
        trained["training"]["distillation"]["max_leaf_nodes"], 4,
        "the table's leaves"
    );
    assert!(json(&dir.join("summary.json"))["leaves"].as_u64().unwrap() <= 4);
}

#[test]
fn algo_and_preset_run_one_algorithm_without_a_chain() {
    let tmp = tempfile::tempdir().unwrap();
    let small = [
        "--max-iterations",
        "1",
        "--simulation-steps",
        "500",
        "--eval-episodes",
        "2",
        "--evaluation-rollouts",
        "5",
        "--quiet",
    ];
    for (name, flags) in [("algo", ["--algo", "dtpo"]), ("preset", ["--preset", "best"])] {
        let dir = tmp.path().join(name);
        let mut args = vec!["train", "--env", "CartPole-v1", "--out", dir.to_str().unwrap()];
        args.extend(flags);
        args.extend(small);
        let line = ok(&dtpo_train(&args));
        assert!(line.get("route").is_none(), "{line}");
        assert!(!dir.join("tree-trained.json").exists(), "{name}");
        let route = &json(&dir.join("config.json"))["route"];
        match name {
            "algo" => assert!(route.is_null(), "--algo records no route: {route}"),
            _ => assert_eq!(route["name"], "dtpo"),
        }
    }
}

#[test]
fn a_flag_no_stage_of_the_route_reads_is_refused_naming_it_and_the_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let out = out.to_str().unwrap();
    let train = |flags: &[&str]| {
        let mut args = vec!["train", "--out", out];
        args.extend(flags);
        dtpo_train(&args)
    };
    // CartPole's auto route distils: DTPO's flags configure nothing there.
    refused(
        &train(&["--env", "CartPole-v1", "--obs-encoding", "fixed:16"]),
        &["--obs-encoding", "viper+refine", "CartPole-v1"],
    );
    refused(
        &train(&["--route", "viper", "--budget", "10"]),
        &["--budget", "route viper"],
    );
    refused(
        &train(&["--route", "dtpo", "--teacher", "t"]),
        &["--teacher", "route dtpo"],
    );
    refused(
        &train(&["--algo", "dtpo-c", "--route", "dtpo+refine"]),
        &["--algo dtpo-c", "--route dtpo+refine"],
    );
    refused(
        &train(&["--algo", "dtpo-c", "--budget", "10"]),
        &["--budget", "--algo dtpo-c"],
    );
    refused(
        &train(&["--algo", "dtpo-c", "--refine-screen", "10"]),
        &["--refine-screen", "--algo dtpo-c"],
    );
    // A screen must leave episodes to run after it.
    refused(
        &train(&[
            "--route",
            "dtpo+refine",
            "--refine-episodes",
            "6",
            "--refine-screen",
            "6",
        ]),
        &["--refine-screen 6", "below", "6 selection episodes"],
    );
    refused(
        &train(&["--route", "dtpo+refine", "--refine-screen", "0"]),
        &["--refine-screen 0", "at least 1"],
    );
    assert!(!Path::new(out).exists(), "nothing written");
}

/// A screened refinement (`--refine-episodes 6 --refine-screen 2`): recorded in config.json and
/// in the refined tree's note, never worse on its episodes, deterministic, and resumed from
/// inside the refinement to the same final tree.
#[test]
fn a_screened_refinement_is_recorded_deterministic_and_resumes_to_the_same_tree() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |dir: &Path| chain_with(dir, "2", "40", &["--refine-episodes", "6", "--refine-screen", "2"]);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&a);
    let config = json(&a.join("config.json"));
    assert_eq!(config["route"]["refine"]["episodes"], 6);
    assert_eq!(config["route"]["refine"]["screen"], 2);
    let note = json(&a.join("tree.json"))["training"]["refine"].clone();
    assert_eq!(
        (note["search_episodes"].clone(), note["screen_episodes"].clone()),
        (6.into(), 2.into())
    );
    assert!(
        note["search_return_after"].as_f64() >= note["search_return_before"].as_f64(),
        "{note}"
    );
    run(&b);
    let want = final_tree(&a);
    assert_eq!(final_tree(&b), want, "same seed, same screened refinement");
    // Stopped in the refinement: the trained tree kept, no final summary yet.
    std::fs::copy(b.join("tree-trained.json"), b.join("tree.json")).unwrap();
    std::fs::remove_file(b.join("summary.json")).unwrap();
    ok(&dtpo_train(&["train", "--resume", b.to_str().unwrap(), "--quiet"]));
    assert_eq!(final_tree(&b), want);
}

/// MountainCarContinuous-v0 with a 2-leaf tree and a refinement of at most 400 trees: several
/// rounds of ≈ 50 evaluations each (4 on seed 2), so a signal can land between two of them.
fn small_refining_chain(dir: &Path) -> Vec<String> {
    [
        "train",
        "--env",
        "MountainCarContinuous-v0",
        "--route",
        "dtpo+refine",
        "--max-leaf-nodes",
        "2",
        "--max-iterations",
        "2",
        "--simulation-steps",
        "2000",
        "--eval-interval",
        "1",
        "--eval-episodes",
        "3",
        "--evaluation-rollouts",
        "20",
        "--polish-episodes",
        "0",
        "--budget",
        "400",
        "--seed",
        "2",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]
    .map(str::to_owned)
    .to_vec()
}

#[test]
fn sigint_in_the_refinement_saves_where_it_stands_and_the_run_resumes_to_the_same_tree() {
    let root = tempfile::tempdir().unwrap();
    let (whole, stopped) = (root.path().join("whole"), root.path().join("stopped"));
    let args = small_refining_chain(&whole);
    let line = ok(&dtpo_train(&args.iter().map(String::as_str).collect::<Vec<_>>()));
    assert!(
        line["rounds_run"].as_u64().unwrap() >= 3,
        "too few rounds to stop between: {line}"
    );
    assert!(whole.join("refine-checkpoint.bin").is_file());

    let child = std::process::Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(small_refining_chain(&stopped))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // SIGINT once the first round's checkpoint is on disk: the search is in a later round.
    let checkpoint = stopped.join("refine-checkpoint.bin");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !checkpoint.is_file() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{message}");
    assert!(
        message.contains("stopped by SIGINT in the refinement stage after ")
            && message.contains(" of at most 400 trees (")
            && message.contains(&format!("dtpo-train train --resume {}", stopped.display())),
        "{message}"
    );
    assert_eq!(message.lines().count(), 1, "{message}");
    assert!(
        !stopped.join("summary.json").exists(),
        "no final summary before the search ends"
    );
    assert!(stopped.join("tree-trained.json").is_file());

    let resumed = ok(&dtpo_train(&[
        "train",
        "--resume",
        stopped.to_str().unwrap(),
        "--quiet",
    ]));
    assert_eq!(final_tree(&stopped), final_tree(&whole));
    assert_eq!(resumed["evaluations"], line["evaluations"]);
    assert_eq!(resumed["rounds_run"], line["rounds_run"]);
}

/// MountainCar-v0's route at toy sizes: DTPO for 2 iterations, a refinement of 10 trees, then
/// 2 DAgger iterations of 300 steps labelled by rollouts of the refined tree.
fn rollout_chain(dir: &Path) -> Value {
    ok(&dtpo_train(&[
        "train",
        "--env",
        "MountainCar-v0",
        "--route",
        "dtpo+refine+rollout",
        "--max-leaf-nodes",
        "4",
        "--max-iterations",
        "2",
        "--simulation-steps",
        "2000",
        "--eval-interval",
        "1",
        "--eval-episodes",
        "3",
        "--evaluation-rollouts",
        "20",
        "--polish-episodes",
        "0",
        "--budget",
        "10",
        "--rollout-iterations",
        "2",
        "--rollout-steps",
        "300",
        "--seed",
        "4",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]))
}

#[test]
fn a_rollout_route_distils_the_refined_tree_and_resumes_to_the_same_final_tree() {
    let root = tempfile::tempdir().unwrap();
    let whole = root.path().join("whole");
    let line = rollout_chain(&whole);
    assert_eq!(line["route"], "dtpo+refine+rollout");
    for kept in [
        "tree-trained.json",
        "tree-refined.json",
        "summary-refined.json",
        "rollout/teacher-tree.json",
    ] {
        assert!(whole.join(kept).is_file(), "{kept}");
    }
    // The student is the final tree, its held-out return the run's; the teacher the refined tree.
    assert_eq!(
        std::fs::read(whole.join("tree.json")).unwrap(),
        std::fs::read(whole.join("rollout/tree.json")).unwrap()
    );
    assert_eq!(
        std::fs::read(whole.join("tree-refined.json")).unwrap(),
        std::fs::read(whole.join("rollout/teacher-tree.json")).unwrap()
    );
    let (s, student) = (
        json(&whole.join("summary.json")),
        json(&whole.join("rollout/summary.json")),
    );
    assert_eq!(s["mean_return"], student["mean_return"]);
    assert_eq!(s["mean_return"].as_f64(), line["mean_return"].as_f64());
    assert_eq!(
        json(&whole.join("config.json"))["route"]["rollout"],
        serde_json::json!({"iterations": 2, "steps_per_iteration": 300})
    );
    let student_config = json(&whole.join("rollout/config.json"));
    assert_eq!(student_config["distill"]["max_leaf_nodes"], 4);
    assert_eq!(student_config["distill"]["seed"], 4);

    // Killed in the rollout stage after its last checkpoint: the resume finishes it.
    let parts = root.path().join("parts");
    rollout_chain(&parts);
    for f in ["tree.json", "summary.json", "rollout/tree.json", "rollout/summary.json"] {
        std::fs::remove_file(parts.join(f)).unwrap();
    }
    ok(&dtpo_train(&["train", "--resume", parts.to_str().unwrap(), "--quiet"]));
    assert_eq!(final_tree(&whole), final_tree(&parts));
    // Killed before the rollout stage began: it starts on resume, to the same tree.
    std::fs::remove_dir_all(parts.join("rollout")).unwrap();
    ok(&dtpo_train(&["train", "--resume", parts.to_str().unwrap(), "--quiet"]));
    assert_eq!(final_tree(&whole), final_tree(&parts));
}

#[test]
fn a_rollout_route_on_a_box_plant_or_its_flags_on_another_route_are_refused() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let o = out.to_str().unwrap();
    refused(
        &dtpo_train(&[
            "train",
            "--env",
            "MountainCarContinuous-v0",
            "--route",
            "dtpo+refine+rollout",
            "--out",
            o,
        ]),
        &["dtpo+refine+rollout", "MountainCarContinuous-v0", "box of actions"],
    );
    assert!(!out.exists(), "nothing is written for a refused route");
    refused(
        &dtpo_train(&[
            "train",
            "--env",
            "MountainCar-v0",
            "--route",
            "dtpo+refine",
            "--rollout-steps",
            "5",
            "--out",
            o,
        ]),
        &["--rollout-steps", "dtpo+refine"],
    );
    assert!(!out.exists());
}
