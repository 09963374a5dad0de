//! The gymnasium bridge (`--env gym:ID`) end to end: training, `eval`, `show`, codegen and
//! `polish` on bridged trees, PPO through the bridge, lockstep evaluation against one episode at a
//! time, the one-line errors (no Python, no gymnasium, unknown id, unsupported space), a
//! bridge killed mid-run, resumed to the same tree as an uninterrupted run, and the bridge's
//! worker processes: the same results for any number of them, and a worker that dies, hangs or
//! answers nonsense reported by name, every worker reaped.
//!
//! These need a Python with gymnasium (`$DTPO_PYTHON`, else `python3`). Without one each test
//! says so and passes, unless `DTPO_REQUIRE_GYM=1` (as `.ci/run` sets), which makes it fail:
//! CI never skips them silently.

mod common;

use common::{dtpo_train, refused, stderr};
use dtpo_train::sim::rollout;
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// True when gymnasium can be imported; otherwise false (the test returns), or a failure when
/// `DTPO_REQUIRE_GYM=1`.
fn gym_available() -> bool {
    let python = dtpo_train::sim::gym::python();
    let ok = Command::new(&python)
        .args(["-c", "import gymnasium"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var("DTPO_REQUIRE_GYM").as_deref() != Ok("1"),
            "DTPO_REQUIRE_GYM=1 but {python} cannot import gymnasium (pip install gymnasium==1.4.0)"
        );
        eprintln!("skipped: {python} cannot import gymnasium (set DTPO_REQUIRE_GYM=1 to make this a failure)");
    }
    ok
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", stderr(out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A small CartPole run through the bridge.
fn cartpole_args<'a>(dir: &'a str, iterations: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--route",
        "dtpo",
        "--env",
        "gym:CartPole-v1",
        "--out",
        dir,
        "--max-iterations",
        iterations,
        "--simulation-steps",
        "1000",
        "--max-leaf-nodes",
        "8",
        "--eval-interval",
        "2",
        "--eval-episodes",
        "5",
        "--evaluation-rollouts",
        "20",
        "--quiet",
    ]
}

fn tree_of(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("tree.json")).unwrap()).unwrap()
}

#[test]
fn a_bridged_cartpole_trains_reproducibly_and_its_tree_evaluates_shows_and_compiles() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let summary: serde_json::Value =
        serde_json::from_str(&ok(&dtpo_train(&cartpole_args(a.to_str().unwrap(), "6")))).unwrap();
    ok(&dtpo_train(&cartpole_args(b.to_str().unwrap(), "6")));
    let (ta, tb) = (tree_of(&a), tree_of(&b));
    assert_eq!(ta["tree"], tb["tree"], "same seed, same tree");
    assert_eq!(ta["training"]["final_evaluation"], tb["training"]["final_evaluation"]);
    assert_eq!(ta["env"], "gym:CartPole-v1");
    // The native plant's names, and its preset (the config differs from native only in env).
    assert_eq!(
        ta["features"],
        serde_json::json!(["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"])
    );
    let config: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["algo"], "dtpo");
    assert_eq!(summary["target_return"], 475.0);

    // eval on the final stream gives the training run's final figure
    let tree = a.join("tree.json");
    let eval: serde_json::Value =
        serde_json::from_str(&ok(&dtpo_train(&["eval", tree.to_str().unwrap(), "--episodes", "20"]))).unwrap();
    assert_eq!(eval["mean_return"], summary["mean_return"]);
    // start states as reset seeds
    let seeds = tmp.path().join("seeds.json");
    std::fs::write(&seeds, "[0, 1, 2]").unwrap();
    let by_seed: serde_json::Value = serde_json::from_str(&ok(&dtpo_train(&[
        "eval",
        tree.to_str().unwrap(),
        "--initial-states",
        seeds.to_str().unwrap(),
    ])))
    .unwrap();
    assert_eq!(by_seed["episodes"], 3);

    let rules = ok(&dtpo_train(&["show", tree.to_str().unwrap()]));
    assert!(rules.contains("pole_"), "{rules}");
    let doc = dtpo_core::format::read_tree_json(
        &std::fs::read(&tree).unwrap(),
        dtpo_core::format::ReadOptions::default(),
    )
    .unwrap();
    let code = dtpo_codegen::generate(&doc, &dtpo_codegen::Options::default()).unwrap();
    assert!(code.contains("pub fn act"), "{code}");
}

#[test]
fn lockstep_evaluation_equals_one_episode_at_a_time() {
    if !gym_available() {
        return;
    }
    let plant = dtpo_train::sim::registry::make("gym:CartPole-v1").unwrap();
    // More start states than one lockstep group, so that groups are exercised too.
    let n = rollout::LOCKSTEP_EPISODES + 6;
    let starts = rollout::final_start_states(plant.as_ref(), 3, n);
    let controller = |obs: &[f32], action: &mut [f32]| {
        action[0] = if obs[2] + 0.3 * obs[3] + 0.01 * obs[1] > 0.0 {
            1.0
        } else {
            0.0
        };
    };
    let together = rollout::evaluate_with(plant.as_ref(), &starts, 0.99, controller);
    let mut env = plant.clone_box();
    let mut obs = vec![0.0f32; 4];
    let mut action = [0.0f32];
    for (i, start) in starts.iter().enumerate() {
        env.restore(start).unwrap();
        env.observation(&mut obs);
        let mut ret = 0.0;
        loop {
            controller(&obs, &mut action);
            let s = env.step(&action, &mut obs);
            ret += s.reward;
            if s.done() {
                break;
            }
        }
        assert_eq!(ret, together.returns[i], "episode {i}");
    }
    assert!(together.returns.iter().any(|r| *r > 100.0), "{:?}", together.returns);
    // A mid-episode state restores by replaying its actions.
    env.restore(&starts[0]).unwrap();
    for _ in 0..10 {
        env.step(&[1.0], &mut obs);
    }
    let saved = env.save();
    assert_eq!(saved.elapsed, 10);
    let mut other = plant.clone_box();
    other.restore(&saved).unwrap();
    let mut replayed = vec![0.0f32; 4];
    other.observation(&mut replayed);
    assert_eq!(replayed, obs);
}

#[test]
fn bridge_failures_are_one_line_with_exit_code_2() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r");
    let out = out.to_str().unwrap();
    refused(
        &dtpo_train(&["train", "--env", "gym:NoSuchEnv-v0", "--out", out, "--quiet"]),
        &["gym:NoSuchEnv-v0", "NoSuchEnv"],
    );
    refused(
        &dtpo_train(&["train", "--env", "gym:Blackjack-v1", "--out", out, "--quiet"]),
        &["gym:Blackjack-v1", "observation space Tuple", "not supported"],
    );
    let run = |python: &str| {
        Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
            .args(["train", "--env", "gym:CartPole-v1", "--out", out, "--quiet"])
            .env("DTPO_PYTHON", python)
            .output()
            .unwrap()
    };
    refused(
        &run("/nonexistent/python3"),
        &["/nonexistent/python3 not found", "DTPO_PYTHON"],
    );
    // A Python without gymnasium: this one, told to ignore its site-packages.
    let bare = tmp.path().join("bare-python");
    std::fs::write(
        &bare,
        format!("#!/bin/sh\nexec {} -S \"$@\"\n", dtpo_train::sim::gym::python()),
    )
    .unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&bare, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    refused(
        &run(bare.to_str().unwrap()),
        &["is not installed", "pip install gymnasium"],
    );
    assert!(!Path::new(out).exists(), "a refused start leaves no run directory");
}

/// The direct children of process `pid` (Linux).
fn children(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

#[test]
#[cfg(target_os = "linux")]
fn a_run_whose_bridge_is_killed_resumes_to_the_same_tree() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
    ok(&dtpo_train(&cartpole_args(whole.to_str().unwrap(), "16")));

    let child = Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(cartpole_args(part.to_str().unwrap(), "16"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let metrics = part.join("metrics.csv");
    while std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().count()) < 4 {
        assert!(Instant::now() < deadline, "the run made no progress");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The bridge's first worker, and a second one if an evaluation has started it.
    let bridges = children(child.id());
    assert!(
        (1..=2).contains(&bridges.len()),
        "one or two bridge workers: {bridges:?}"
    );
    let killed = Command::new("kill")
        .args(["-9", &bridges[0].to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    refused(&out, &["gymnasium bridge", "killed by signal 9", "--resume"]);

    ok(&dtpo_train(&["train", "--resume", part.to_str().unwrap(), "--quiet"]));
    let (a, b) = (tree_of(&whole), tree_of(&part));
    assert_eq!(a["tree"], b["tree"]);
    assert_eq!(a["training"]["final_evaluation"], b["training"]["final_evaluation"]);
    let rows = |d: &Path| -> Vec<String> {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells.remove(2); // wall seconds
                cells.join(",")
            })
            .collect()
    };
    assert_eq!(rows(&whole), rows(&part));
}

#[test]
fn ppo_and_polish_run_through_the_bridge() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let ppo = tmp.path().join("ppo");
    let summary = ok(&dtpo_train(&[
        "train",
        "--env",
        "gym:CartPole-v1",
        "--algo",
        "ppo",
        "--total-timesteps",
        "2048",
        "--eval-interval",
        "2",
        "--evaluation-rollouts",
        "5",
        "--out",
        ppo.to_str().unwrap(),
        "--quiet",
    ]));
    assert!(summary.contains("\"env\":\"gym:CartPole-v1\""), "{summary}");
    // 2048 steps are 4 iterations of 4 × 128: evaluated after the 2nd and the 4th only.
    let rows: Vec<String> = std::fs::read_to_string(ppo.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap_or("").to_owned())
        .collect();
    assert_eq!(rows.len(), 4, "{rows:?}");
    assert!(
        rows[0].is_empty() && !rows[1].is_empty() && rows[2].is_empty() && !rows[3].is_empty(),
        "{rows:?}"
    );

    // DTPO-c on a bridged box plant, then the leaf polish on it.
    let pend = tmp.path().join("pend");
    ok(&dtpo_train(&[
        "train",
        "--route",
        "dtpo",
        "--env",
        "gym:Pendulum-v1",
        "--out",
        pend.to_str().unwrap(),
        "--max-iterations",
        "3",
        "--simulation-steps",
        "1000",
        "--max-leaf-nodes",
        "4",
        "--eval-interval",
        "1",
        "--eval-episodes",
        "3",
        "--evaluation-rollouts",
        "5",
        "--polish-episodes",
        "0",
        "--quiet",
    ]));
    assert_eq!(
        tree_of(&pend)["features"],
        serde_json::json!(["cos_theta", "sin_theta", "theta_dot"])
    );
    // The leaf polish on it (the library call: `dtpo-train polish` always reports on 1000
    // held-out episodes, which take longer than this test should).
    let loaded = dtpo_train::store::artifacts::read_policy(&pend.join("tree.json")).unwrap();
    let (_, report) =
        dtpo_train::algo::polish::polish(loaded.plant.as_ref(), &loaded.policy, loaded.encoding, 1, 3, 1, 5).unwrap();
    assert!(report.search_after >= report.search_before, "{report:?}");
}

/// `sitecustomize.py` for the bridge's Python: with `DTPO_TEST_HANG_AFTER=N` in its environment,
/// CartPole's `step` sleeps for an hour from the (N+1)-th call on.
const HANG: &str = r#"
import os
_after = int(os.environ.get("DTPO_TEST_HANG_AFTER", "0"))
if _after:
    import time
    from gymnasium.envs.classic_control import cartpole
    _step = cartpole.CartPoleEnv.step
    _calls = [0]
    def _hanging_step(self, action):
        _calls[0] += 1
        if _calls[0] > _after:
            time.sleep(3600)
        return _step(self, action)
    cartpole.CartPoleEnv.step = _hanging_step
"#;

#[test]
fn a_bridge_that_hangs_in_step_is_killed_at_the_deadline_and_the_run_resumes_to_the_same_tree() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
    ok(&dtpo_train(&cartpole_args(whole.to_str().unwrap(), "6")));

    let site = tmp.path().join("site");
    std::fs::create_dir(&site).unwrap();
    std::fs::write(site.join("sitecustomize.py"), HANG).unwrap();
    let mut args = cartpole_args(part.to_str().unwrap(), "6");
    args.extend(["--bridge-timeout", "3"]);
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(&args)
        .env("PYTHONPATH", &site)
        .env("DTPO_TEST_HANG_AFTER", "2500")
        .output()
        .unwrap();
    let waited = started.elapsed();
    refused(&out, &["gymnasium bridge", "did not answer", "within 3 s", "--resume"]);
    assert!(waited < Duration::from_secs(50), "{waited:?}");
    let done = dtpo_train::store::run::load_checkpoint(&part).unwrap().iteration;
    assert!((1..6).contains(&done), "stopped mid-run at its checkpoint: {done}");

    ok(&dtpo_train(&["train", "--resume", part.to_str().unwrap(), "--quiet"]));
    let (a, b) = (tree_of(&whole), tree_of(&part));
    assert_eq!(a["tree"], b["tree"]);
    assert_eq!(a["training"]["final_evaluation"], b["training"]["final_evaluation"]);
}

/// The same CartPole run with `--bridge-workers W`, its tree and its metrics without the wall
/// seconds.
fn cartpole_with_workers(dir: &Path, workers: &str) -> (serde_json::Value, Vec<String>) {
    let mut args = cartpole_args(dir.to_str().unwrap(), "4");
    // 4 environments per rollout: the rollouts step in lockstep groups too.
    args.extend(["--num-envs", "4", "--bridge-workers", workers]);
    ok(&dtpo_train(&args));
    let rows = std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(2); // wall seconds
            cells.join(",")
        })
        .collect();
    (tree_of(dir), rows)
}

#[test]
fn results_are_the_same_whatever_the_number_of_bridge_workers() {
    if !gym_available() {
        return;
    }
    use dtpo_train::sim::gym::{GymOptions, GymPlant};
    let with = |id: &str, workers: usize| {
        let options = GymOptions {
            workers,
            ..GymOptions::default()
        };
        GymPlant::spawn_with(id, None, &options).unwrap()
    };
    // Evaluations: more episodes than one lockstep group, an odd number so that the workers'
    // shares differ.
    let n = rollout::LOCKSTEP_EPISODES + 7;
    let cartpole = |obs: &[f32], action: &mut [f32]| {
        action[0] = if obs[2] + 0.3 * obs[3] + 0.01 * obs[1] > 0.0 {
            1.0
        } else {
            0.0
        };
    };
    let one = with("gym:CartPole-v1", 1);
    let starts = rollout::final_start_states(&one, 3, n);
    let base = rollout::evaluate_with(&one, &starts, 0.99, cartpole);
    assert_eq!(one.worker_pids().len(), 1);
    for workers in [2, 3] {
        let plant = with("gym:CartPole-v1", workers);
        let got = rollout::evaluate_with(&plant, &starts, 0.99, cartpole);
        assert_eq!(got.returns, base.returns, "{workers} workers");
        assert_eq!(got.discounted, base.discounted, "{workers} workers");
        assert_eq!(plant.worker_pids().len(), workers);
    }
    // LunarLander (Box2D), when it is installed: a heavier step, episodes of many lengths.
    let python = dtpo_train::sim::gym::python();
    if Command::new(&python)
        .args(["-c", "import Box2D"])
        .output()
        .is_ok_and(|o| o.status.success())
    {
        let lander = |obs: &[f32], action: &mut [f32]| {
            // Fire the main engine when falling fast, turn against the tilt.
            action[0] = if obs[3] < -0.3 {
                2.0
            } else if obs[4] > 0.1 {
                3.0
            } else if obs[4] < -0.1 {
                1.0
            } else {
                0.0
            };
        };
        let one = with("gym:LunarLander-v3", 1);
        let starts = rollout::final_start_states(&one, 5, 20);
        let base = rollout::evaluate_with(&one, &starts, 0.99, lander);
        let two = with("gym:LunarLander-v3", 2);
        let got = rollout::evaluate_with(&two, &starts, 0.99, lander);
        assert_eq!(got.returns, base.returns);
        assert_eq!(got.discounted, base.discounted);
    } else {
        eprintln!("LunarLander skipped: {python} cannot import Box2D");
    }

    // Training: rollouts of 4 environments, evaluations, the final report.
    let tmp = tempfile::tempdir().unwrap();
    let (mut a, ra) = cartpole_with_workers(&tmp.path().join("w1"), "1");
    let (mut b, rb) = cartpole_with_workers(&tmp.path().join("w2"), "2");
    for t in [&mut a, &mut b] {
        t["training"]["wall_seconds"] = serde_json::Value::Null;
    }
    assert_eq!(a["tree"], b["tree"]);
    assert_eq!(a["training"], b["training"]);
    assert_eq!(ra, rb);
    // `eval` through the command line.
    let tree = tmp.path().join("w1/tree.json");
    let eval = |workers: &str| {
        ok(&dtpo_train(&[
            "eval",
            tree.to_str().unwrap(),
            "--episodes",
            "70",
            "--bridge-workers",
            workers,
        ]))
    };
    assert_eq!(eval("1"), eval("2"));
}

/// `sitecustomize.py` for the bridge's Python: the worker numbered `$DTPO_TEST_BAD_WORKER`
/// (the bridge sets `$DTPO_BRIDGE_WORKER` in each) misbehaves in CartPole's `step` from its
/// `$DTPO_TEST_BAD_AFTER`-th call on: `exit` ends the process with code 3, `garble` returns an
/// observation of five values, `hang` sleeps for an hour.
const BAD_WORKER: &str = r#"
import os
_bad = os.environ.get("DTPO_TEST_BAD_WORKER")
if _bad and _bad == os.environ.get("DTPO_BRIDGE_WORKER"):
    import numpy as np
    from gymnasium.envs.classic_control import cartpole
    _step = cartpole.CartPoleEnv.step
    _calls = [0]
    _after = int(os.environ.get("DTPO_TEST_BAD_AFTER", "0"))
    _how = os.environ.get("DTPO_TEST_BAD_HOW", "exit")
    def _bad_step(self, action):
        _calls[0] += 1
        o, r, te, tr, info = _step(self, action)
        if _calls[0] > _after:
            if _how == "exit":
                os._exit(3)
            if _how == "hang":
                import time
                time.sleep(3600)
            o = np.append(o, np.float32(0))
        return o, r, te, tr, info
    cartpole.CartPoleEnv.step = _bad_step
"#;

#[test]
fn a_worker_that_dies_hangs_or_answers_nonsense_is_one_error_naming_it() {
    if !gym_available() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let site = tmp.path().join("site");
    std::fs::create_dir(&site).unwrap();
    std::fs::write(site.join("sitecustomize.py"), BAD_WORKER).unwrap();
    for (how, said) in [
        ("exit", "exited with code 3"),
        ("garble", "bytes where"),
        ("hang", "did not answer a step request within 3 s"),
    ] {
        let dir = tmp.path().join(how);
        let mut args = cartpole_args(dir.to_str().unwrap(), "4");
        args.extend(["--num-envs", "4", "--bridge-workers", "2", "--bridge-timeout", "3"]);
        let started = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
            .args(&args)
            .env("PYTHONPATH", &site)
            .env("DTPO_TEST_BAD_WORKER", "2")
            .env("DTPO_TEST_BAD_AFTER", "300")
            .env("DTPO_TEST_BAD_HOW", how)
            .output()
            .unwrap();
        let line = refused(
            &out,
            &["gymnasium bridge", "gym:CartPole-v1 worker 2/2", said, "--resume"],
        );
        assert!(!line.contains("worker 1/2"), "{line}");
        eprintln!("{how}: {line}");
        assert!(started.elapsed() < Duration::from_secs(50), "{:?}", started.elapsed());
    }
}

/// True while process `pid` exists, zombie or not (Linux).
fn exists(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

#[test]
#[cfg(target_os = "linux")]
fn a_killed_worker_fails_the_plant_at_once_and_every_worker_is_reaped() {
    if !gym_available() {
        return;
    }
    use dtpo_train::sim::gym::{GymOptions, GymPlant};
    use dtpo_train::sim::plant::{Plant as _, Transition};
    let options = GymOptions {
        workers: 2,
        ..GymOptions::default()
    };
    let plant = GymPlant::spawn_with("gym:CartPole-v1", None, &options).unwrap();
    let starts = rollout::final_start_states(&plant, 1, 8);
    let mut envs = plant.lockstep(&starts).unwrap();
    let pids = plant.worker_pids();
    assert_eq!(pids.len(), 2, "a group of 8 starts the second worker");
    let which: Vec<usize> = (0..8).collect();
    let mut obs = vec![0.0f32; 8 * 4];
    let blank = Transition {
        reward: 0.0,
        terminated: false,
        truncated: false,
    };
    let mut out = vec![blank; 8];
    envs.step(&which, &[0.0; 8], &mut obs, &mut out);
    let killed = Command::new("kill")
        .args(["-9", &pids[1].to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let started = Instant::now();
    let failure = dtpo_train::sim::failure::catch_plant_failure(|| {
        envs.step(&which, &[1.0; 8], &mut obs, &mut out);
    })
    .unwrap_err()
    .to_string();
    assert!(started.elapsed() < Duration::from_secs(10), "{:?}", started.elapsed());
    assert!(
        failure.contains("gym:CartPole-v1 worker 2/2") && failure.contains("killed by signal 9"),
        "{failure}"
    );
    // Both workers are gone and reaped (no zombie), before the plant is dropped.
    for pid in &pids {
        assert!(!exists(*pid), "worker {pid} is still there");
    }
    // Later requests fail the same way at once.
    let again = dtpo_train::sim::failure::catch_plant_failure(|| {
        envs.step(&which, &[1.0; 8], &mut obs, &mut out);
    })
    .unwrap_err()
    .to_string();
    assert_eq!(again, failure);
    drop(envs);
    drop(plant);

    // A plant dropped whole reaps its workers too.
    let plant = GymPlant::spawn_with("gym:CartPole-v1", None, &options).unwrap();
    drop(plant.lockstep(&starts));
    let pids = plant.worker_pids();
    assert_eq!(pids.len(), 2);
    drop(plant);
    for pid in &pids {
        assert!(!exists(*pid), "worker {pid} is still there");
    }
}
