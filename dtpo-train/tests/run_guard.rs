//! Runs that nothing can corrupt or hang (issue 22): one process per run directory, SIGTERM and
//! SIGINT stopping after a checkpoint with the shell's exit codes, and a full disk refused in one
//! line with the previous checkpoint loadable. (A bridge past its deadline: `gym_bridge.rs`.)

#![cfg(unix)]

mod common;

use common::{dtpo_train, refused, stderr};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A small Pendulum DTPO run of `iterations` into `dir` (no polish or refinement: their final
/// searches are slow).
fn pendulum_args(dir: &Path, iterations: usize) -> Vec<String> {
    let mut args: Vec<String> = ["train", "--route", "dtpo", "--env", "Pendulum-v1", "--out"]
        .map(String::from)
        .to_vec();
    args.push(dir.display().to_string());
    for (flag, value) in [
        ("--max-iterations", iterations.to_string()),
        ("--simulation-steps", "1000".into()),
        ("--max-leaf-nodes", "8".into()),
        ("--eval-interval", "2".into()),
        ("--eval-episodes", "3".into()),
        ("--evaluation-rollouts", "20".into()),
        ("--polish-episodes", "0".into()),
    ] {
        args.extend([flag.to_owned(), value]);
    }
    args.push("--quiet".into());
    args
}

fn spawn(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn run(args: &[String]) -> Output {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    dtpo_train(&args)
}

fn ok(out: &Output) {
    assert!(out.status.success(), "{}", stderr(out));
}

/// Waits until `dir`'s metrics.csv has `rows` data rows (so that many checkpoints are written).
fn wait_for_rows(dir: &Path, rows: usize, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(120);
    let metrics = dir.join("metrics.csv");
    while std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().count()) < rows + 1 {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before {rows} rows");
        assert!(Instant::now() < deadline, "the run made no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, name: &str) {
    let status = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// metrics.csv without its wall-seconds column.
fn rows(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split(',').collect();
            cells.remove(2);
            cells.join(",")
        })
        .collect()
}

fn tree_of(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("tree.json")).unwrap()).unwrap()
}

fn same_run(whole: &Path, part: &Path) {
    let (a, b) = (tree_of(whole), tree_of(part));
    assert_eq!(a["tree"], b["tree"]);
    assert_eq!(a["training"]["final_evaluation"], b["training"]["final_evaluation"]);
    assert_eq!(rows(whole), rows(part));
}

#[test]
fn a_live_run_directory_is_refused_to_a_second_process_naming_its_pid_until_the_holder_dies() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut live = spawn(&pendulum_args(&dir, 400));
    wait_for_rows(&dir, 1, &mut live);
    let pid = format!("pid {}", live.id());
    let shown = dir.display().to_string();
    // --resume, --out and polish into it are refused (exit 2, one line naming the directory and pid).
    refused(
        &dtpo_train(&["train", "--resume", &shown, "--quiet"]),
        &[&shown, &pid, "in use"],
    );
    refused(&run(&pendulum_args(&dir, 3)), &[&shown, "--resume"]);
    let tree = dir.join("tree.json");
    let polished = dir.join("polished.json");
    refused(
        &dtpo_train(&[
            "polish",
            tree.to_str().unwrap(),
            "--out",
            polished.to_str().unwrap(),
            "--episodes",
            "2",
        ]),
        &[&shown, &pid],
    );
    assert!(!polished.exists());
    // The lock dies with its process: after kill -9 the run resumes at once.
    signal(&live, "KILL");
    live.wait().unwrap();
    let mut again = spawn(&["train".into(), "--resume".into(), shown.clone(), "--quiet".into()]);
    let holder = again.id().to_string();
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::read_to_string(dir.join(".lock")).unwrap_or_default().trim() != holder {
        assert!(again.try_wait().unwrap().is_none(), "the resume ended");
        assert!(Instant::now() < deadline, "the resume did not take the lock");
        std::thread::sleep(Duration::from_millis(5));
    }
    again.kill().unwrap();
    again.wait().unwrap();
}

#[test]
fn two_trains_started_together_on_one_new_directory_one_runs_and_one_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let args = pendulum_args(&dir, 2);
    let (a, b) = (spawn(&args), spawn(&args));
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let (won, lost) = if a.status.success() { (a, b) } else { (b, a) };
    ok(&won);
    refused(&lost, &[&dir.display().to_string()]);
    assert!(dir.join("summary.json").exists());
}

#[test]
fn sigterm_and_sigint_stop_after_a_checkpoint_and_the_resumed_run_ends_as_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
    const ITERATIONS: usize = 30;
    ok(&run(&pendulum_args(&whole, ITERATIONS)));

    let mut child = spawn(&pendulum_args(&part, ITERATIONS));
    wait_for_rows(&part, 1, &mut child);
    signal(&child, "TERM");
    let out = child.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(143), "{message}");
    assert_eq!(message.lines().count(), 1, "{message}");
    let resume = format!("dtpo-train train --resume {}", part.display());
    assert!(message.contains("SIGTERM") && message.contains(&resume), "{message}");
    assert!(!part.join("summary.json").exists(), "stopped before the end");
    let done = dtpo_train::store::run::load_checkpoint(&part).unwrap().iteration;
    assert!((1..ITERATIONS).contains(&done), "{done}");

    // Ctrl-C: the same, with 130.
    let mut child = spawn(&[
        "train".into(),
        "--resume".into(),
        part.display().to_string(),
        "--quiet".into(),
    ]);
    wait_for_rows(&part, done + 1, &mut child);
    signal(&child, "INT");
    let out = child.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{message}");
    assert!(message.contains("SIGINT") && message.contains(&resume), "{message}");

    ok(&dtpo_train(&["train", "--resume", part.to_str().unwrap(), "--quiet"]));
    same_run(&whole, &part);
}

/// A tmpfs mounted at a new directory, unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// `None` (with the reason printed) where this process may not mount.
    fn mount(at: PathBuf, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(&at).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&at)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Tmpfs(at)),
            Ok(o) => {
                eprintln!("skipped: cannot mount a tmpfs ({})", stderr(&o).trim());
                None
            }
            Err(e) => {
                eprintln!("skipped: cannot run mount ({e})");
                None
            }
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_is_one_line_with_exit_code_2_and_the_last_checkpoint_stays_loadable() {
    let tmp = tempfile::tempdir().unwrap();
    // Too small for a first checkpoint: refused at the start.
    let Some(tiny) = Tmpfs::mount(tmp.path().join("tiny"), "64k") else {
        return;
    };
    let line = refused(
        &run(&pendulum_args(&tiny.0.join("run"), 3)),
        &["No space left on device"],
    );
    assert!(!line.contains("panicked"), "{line}");
    drop(tiny);

    // Full mid-run: the checkpoint before stays whole.
    let Some(fs) = Tmpfs::mount(tmp.path().join("fs"), "4m") else {
        return;
    };
    let dir = fs.0.join("run");
    let mut child = spawn(&pendulum_args(&dir, 400));
    wait_for_rows(&dir, 2, &mut child);
    let mut filler = std::fs::File::create(fs.0.join("filler")).unwrap();
    let block = vec![0u8; 4096];
    while std::io::Write::write_all(&mut filler, &block).is_ok() {}
    let out = child.wait_with_output().unwrap();
    let line = refused(&out, &["No space left on device", &dir.display().to_string()]);
    assert!(!line.contains("panicked"), "{line}");
    let checkpoint = dtpo_train::store::run::load_checkpoint(&dir).unwrap();
    assert!(checkpoint.iteration >= 1, "{}", checkpoint.iteration);
    // No half-written file: the run's files, and its temporary files gone.
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let allowed = [".lock", "checkpoint.bin", "config.json", "metrics.csv", "tree.json"];
    assert!(names.iter().all(|n| allowed.contains(&n.as_str())), "{names:?}");
    serde_json::from_slice::<serde_json::Value>(&std::fs::read(dir.join("tree.json")).unwrap()).unwrap();
    // With room again the run goes on from that checkpoint.
    drop(filler);
    std::fs::remove_file(fs.0.join("filler")).unwrap();
    let mut resumed = spawn(&[
        "train".into(),
        "--resume".into(),
        dir.display().to_string(),
        "--quiet".into(),
    ]);
    wait_for_rows(&dir, checkpoint.iteration + 1, &mut resumed);
    resumed.kill().unwrap();
    resumed.wait().unwrap();
}

#[test]
fn a_sweep_on_a_locked_directory_is_refused_before_any_run_and_its_runs_lock_their_own() {
    let tmp = tempfile::tempdir().unwrap();
    let held = dtpo_train::store::lock::DirLock::acquire(tmp.path()).unwrap();
    let root = tmp.path().display().to_string();
    let sweep = || {
        dtpo_train(&[
            "sweep",
            "--study",
            "comparison",
            "--seeds",
            "1",
            "--max-iterations",
            "1",
            "--simulation-steps",
            "500",
            "--evaluation-rollouts",
            "2",
            "--total-timesteps",
            "2048",
            "--jobs",
            "2",
            "--out",
            &root,
        ])
    };
    let out = sweep();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{message}");
    let last = message.lines().last().unwrap_or_default();
    assert!(
        last.contains(&root) && last.contains(&format!("pid {}", std::process::id())),
        "{message}"
    );
    let entries = std::fs::read_dir(tmp.path()).unwrap().count();
    assert_eq!(entries, 1, "nothing but the lock file");
    // Unlocked, the sweep runs: its `train` children lock their own directories below its own.
    drop(held);
    ok(&sweep());
    for setting in ["dtpo-c", "ppo", "rpo"] {
        let run = tmp.path().join(setting).join("seed1");
        assert!(
            run.join("summary.json").exists() && run.join(".lock").exists(),
            "{setting}"
        );
    }
}

/// Pendulum, whose process "dies" (a [`PlantFailure`](dtpo_train::sim::plant::PlantFailure)) once
/// `left` steps are spent, across all its copies.
#[derive(Debug)]
struct Failing {
    inner: Box<dyn dtpo_train::sim::plant::Plant>,
    left: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl dtpo_train::sim::plant::Plant for Failing {
    fn id(&self) -> String {
        self.inner.id()
    }
    fn features(&self) -> Vec<String> {
        self.inner.features()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_space(&self) -> dtpo_core::env::ActionSpace<Vec<f32>> {
        self.inner.action_space()
    }
    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        self.inner.observation_bounds()
    }
    fn max_episode_steps(&self) -> u32 {
        self.inner.max_episode_steps()
    }
    fn reward_threshold(&self) -> Option<f64> {
        self.inner.reward_threshold()
    }
    fn reset(&mut self, rng: &mut dtpo_train::rng::TrainRng, obs: &mut [f32]) {
        self.inner.reset(rng, obs)
    }
    fn save(&self) -> dtpo_train::sim::plant::PlantState {
        self.inner.save()
    }
    fn restore(&mut self, state: &dtpo_train::sim::plant::PlantState) -> Result<(), dtpo_train::Error> {
        self.inner.restore(state)
    }
    fn observation(&self, obs: &mut [f32]) {
        self.inner.observation(obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> dtpo_train::sim::plant::Transition {
        use std::sync::atomic::Ordering;
        if self.left.fetch_sub(1, Ordering::SeqCst) == 0 {
            self.left.store(0, Ordering::SeqCst);
            dtpo_train::sim::failure::fail("the simulator process exited".into());
        }
        self.inner.step(action, obs)
    }
    fn state_from_json(
        &self,
        value: &serde_json::Value,
    ) -> Result<dtpo_train::sim::plant::PlantState, dtpo_train::Error> {
        self.inner.state_from_json(value)
    }
    fn clone_box(&self) -> Box<dyn dtpo_train::sim::plant::Plant> {
        Box::new(Failing {
            inner: self.inner.clone_box(),
            left: std::sync::Arc::clone(&self.left),
        })
    }
}

#[test]
fn a_failing_plant_is_an_error_from_the_library_its_checkpoint_intact_and_the_directory_unlocked() {
    use dtpo_train::config::{Algo, Preset};
    use dtpo_train::store::run;
    let mut config = dtpo_train::sim::registry::config_for("Pendulum-v1", Preset::Default, Algo::DtpoC);
    (config.simulation_steps, config.max_iterations, config.max_leaf_nodes) = (1000, 6, 4);
    (config.eval_interval, config.eval_episodes, config.evaluation_rollouts) = (2, 3, 5);
    config.polish_episodes = 0;
    let dir = tempfile::tempdir().unwrap();
    let plant = |steps: usize| {
        Box::new(Failing {
            inner: dtpo_train::sim::registry::make("Pendulum-v1").unwrap(),
            left: std::sync::Arc::new(steps.into()),
        })
    };
    let trainer = run::start_with_plant(config, plant(2500), dir.path()).unwrap();
    let err = run::run_to_end(trainer, dir.path(), &mut run::Silent).unwrap_err();
    let failure = err
        .downcast_ref::<dtpo_train::sim::plant::PlantFailure>()
        .expect("a PlantFailure");
    assert_eq!(failure.0, "the simulator process exited");
    let done = run::load_checkpoint(dir.path()).unwrap().iteration;
    assert!((1..6).contains(&done), "{done}");
    // The lock went with the trainer: the run resumes in this process, and ends.
    let again = run::resume_with_plant(dir.path(), plant(usize::MAX)).unwrap();
    assert_eq!(again.iteration(), done);
    let summary = run::run_to_end(again, dir.path(), &mut run::Silent).unwrap();
    assert_eq!(summary.iterations, 6);
}

#[test]
fn a_ppo_run_stops_on_sigterm_after_a_checkpoint_and_resumes_to_the_same_files() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, part) = (tmp.path().join("whole"), tmp.path().join("part"));
    let flags = ["--eval-interval", "5", "--evaluation-rollouts", "5", "--quiet"].map(String::from);
    let args = |dir: &Path| -> Vec<String> {
        let mut a: Vec<String> = [
            "train",
            "--algo",
            "ppo",
            "--env",
            "CartPole-v1",
            "--total-timesteps",
            "20480",
        ]
        .map(String::from)
        .to_vec();
        a.extend(["--out".into(), dir.display().to_string()]);
        a.extend(flags.iter().cloned());
        a
    };
    ok(&run(&args(&whole)));
    let mut child = spawn(&args(&part));
    wait_for_rows(&part, 1, &mut child);
    signal(&child, "TERM");
    let out = child.wait_with_output().unwrap();
    let message = stderr(&out);
    assert_eq!(out.status.code(), Some(143), "{message}");
    assert_eq!(message.lines().count(), 1, "{message}");
    assert!(
        message.contains(&format!("dtpo-train train --resume {}", part.display())),
        "{message}"
    );
    assert!(!part.join("summary.json").exists());
    let mut resume = vec!["train".to_owned(), "--resume".into(), part.display().to_string()];
    resume.extend(flags.iter().cloned());
    ok(&run(&resume));
    assert_eq!(rows(&whole), rows(&part));
    let episodes = |d: &Path| std::fs::read_to_string(d.join("episodes.csv")).unwrap();
    assert_eq!(episodes(&whole), episodes(&part));
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    assert_eq!(summary(&whole)["returns"], summary(&part)["returns"]);
}
