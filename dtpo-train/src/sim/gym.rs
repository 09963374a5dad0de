//! Any gymnasium environment as a [`Plant`], stepped in a Python subprocess (`--env gym:ID`).
//!
//! The trainer starts `bridge/gym_bridge.py` (compiled into the binary, run with
//! `$DTPO_PYTHON`, else `python3`) and speaks a compact binary protocol with it over its stdin
//! and stdout; the protocol is described at the top of that file. One bridge serves every
//! copy of a plant: each copy ([`Plant::clone_box`]) borrows a *lane* (one `gymnasium.make`
//! environment in the bridge) while it runs, and [`Plant::lockstep`] steps many lanes per
//! message, so that rollouts and evaluations pay for the pipe once per step of all their
//! environments rather than once per environment step.
//!
//! # Workers
//! The bridge is [`GymOptions::workers`] Python processes (`--bridge-workers`; default 1,
//! [`crate::sim::deadline::default_workers`] says why), each holding its own lanes. A lockstep
//! group spreads its environments evenly over them (the workers beyond the first start when a
//! group of two or more first needs them), sends each worker its share of a step before
//! reading any reply, and joins the replies in environment order, so that several cores can
//! step the plant. One environment alone (a plant copy
//! stepped by itself) stays on the first worker, one message per step as before. A lane's
//! environment is found again by its state on whichever worker holds it, and a state is a
//! replay log, so nothing depends on which worker steps an environment: results are the same
//! for any number of workers, bit for bit (tested).
//!
//! # States, seeds and reproducibility
//! A gymnasium environment (Box2D, MuJoCo) cannot be snapshotted, so a bridged plant's
//! [`PlantState`] is a replay log: the seed of its last `reset` and the actions taken since, as
//! exact `f32` bits ([`GymState`]). Restoring one is `reset(seed=…)` and the actions again.
//! Reset seeds are drawn from the trainer's random streams, so a run is a pure function of its
//! config and seed, and a run killed with its bridge resumes from its checkpoint to the same
//! tree, as long as the Python environment is deterministic given its seed and actions
//! (gymnasium's own environments are, Box2D included). Fixed start states are reset seeds.
//!
//! A lane keeps its environment's state when its copy lets go of it, so a rollout's
//! environments are found again, without a replay, by the next iteration's rollout.
//!
//! # Failures
//! Starting the bridge reports a missing Python, a missing gymnasium, an unknown id or an
//! unsupported space as an error (one line, naming the space). A bridge that dies once running
//! cannot be reported through the infallible [`Plant::step`]: the plant unwinds with a
//! [`PlantFailure`](crate::sim::plant::PlantFailure) payload, which the library's entry points return as an error
//! ([`crate::sim::failure`]) and `dtpo-train` prints as one line with exit code 2. Every request
//! has a deadline ([`GymOptions::timeout`], 60 s by default, `--bridge-timeout`): a bridge that
//! does not answer in time is killed and fails the same way ([`crate::sim::deadline`]). The
//! failure names the worker and the plant (`gym:CartPole-v1 worker 2/2 (python3, pid 4242) was
//! killed by signal 9`); any failure of one worker (death, silence past the deadline, a refused
//! request, a reply of the wrong size) kills and reaps every worker, and later requests fail
//! the same way at once.

use crate::error::Error;
use crate::rng::TrainRng;
pub use crate::sim::deadline::GymOptions;
use crate::sim::deadline::{FrameReader, RecvError, STARTUP_TIMEOUT, seconds};
use crate::sim::plant::{Lockstep, Plant, PlantState, Transition};
use dtpo_core::env::ActionSpace;
use rand_core::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The prefix of a bridged plant's id: `gym:LunarLander-v3`.
pub const PREFIX: &str = "gym:";

/// The bridge program, run with `python3 -c`.
pub const SCRIPT: &str = include_str!("../../bridge/gym_bridge.py");

/// The environment variable naming the Python interpreter (default `python3`).
pub const PYTHON_VAR: &str = "DTPO_PYTHON";

const SPEC: u8 = 1;
const RESET: u8 = 2;
const STEP: u8 = 3;
const REPLAY: u8 = 4;

/// The gymnasium id inside a bridged id (`gym:CartPole-v1` → `CartPole-v1`), or `None` for a
/// native id.
pub fn gym_id(id: &str) -> Option<&str> {
    id.strip_prefix(PREFIX)
}

/// The interpreter the bridge runs on.
pub fn python() -> String {
    std::env::var(PYTHON_VAR)
        .ok()
        .filter(|p| !p.is_empty())
        .unwrap_or_else(|| "python3".to_owned())
}

/// A bridged plant's state: the seed of the episode's reset and every action since.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GymState {
    /// `env.reset(seed=…)`.
    pub seed: u64,
    /// The actions taken since, `steps × action dim`.
    pub actions: Vec<f32>,
}

/// What the bridge reported of the environment.
#[derive(Debug)]
struct Spec {
    id: String,
    obs_low: Vec<f32>,
    obs_high: Vec<f32>,
    actions: ActionSpace<Vec<f32>>,
    max_episode_steps: u32,
    reward_threshold: Option<f64>,
    features: Vec<String>,
    versions: String,
}

impl Spec {
    fn obs_dim(&self) -> usize {
        self.obs_low.len()
    }

    fn act_dim(&self) -> usize {
        self.actions.dim()
    }
}

/// Feature names of a gymnasium observation: the native port's (`native`) where there is one
/// (so that a bridged tree reads like a native one), gymnasium's documented names for
/// LunarLander, else `x0…`.
fn feature_names(gym_id: &str, obs_dim: usize, native: Option<Vec<String>>) -> Vec<String> {
    if let Some(f) = native
        && f.len() == obs_dim
    {
        return f;
    }
    // gymnasium's LunarLander documentation, "Observation Space".
    const LUNAR: [&str; 8] = [
        "x",
        "y",
        "vx",
        "vy",
        "angle",
        "angular_velocity",
        "left_leg_contact",
        "right_leg_contact",
    ];
    if gym_id.starts_with("LunarLander") && obs_dim == LUNAR.len() {
        return LUNAR.iter().map(|s| (*s).to_owned()).collect();
    }
    (0..obs_dim).map(|i| format!("x{i}")).collect()
}

/// One lane as the bridge holds it while no plant copy uses it.
#[derive(Debug)]
struct Lane {
    /// The worker process holding its environment.
    worker: usize,
    /// Its index in that process.
    local: u32,
    /// The state the lane's environment is in (`None`: unknown or finished: reset before use).
    log: Option<GymState>,
    obs: Vec<f32>,
    busy: bool,
    last_used: u64,
}

/// A plant copy's hold on the bridge: its state, its observation, and the lane that is in that
/// state (if it holds one).
#[derive(Clone, Debug)]
struct Handle {
    log: GymState,
    obs: Vec<f32>,
    lane: Option<u32>,
    /// The episode ended: the lane cannot step on until a reset.
    ended: bool,
}

/// One bridge process: its pipes, and the request and reply it is working on.
#[derive(Debug)]
struct Worker {
    child: Child,
    /// `None` once closed.
    stdin: Option<ChildStdin>,
    /// The replies, each waited for until its request's deadline.
    replies: FrameReader<ChildStdout>,
    /// A reply has come (the first request is allowed [`STARTUP_TIMEOUT`] at least).
    answered: bool,
    stderr_tail: Arc<Mutex<VecDeque<String>>>,
    /// Lanes handed out in its process (the index of its next new lane; lane 0 is the
    /// environment its SPEC request made).
    lanes: u32,
    frame: Vec<u8>,
    reply: Vec<u8>,
}

/// The bridge: its worker processes and their lanes. Every message of a group goes out before
/// any reply is read, so the workers step their shares at the same time.
#[derive(Debug)]
struct Bridge {
    /// Started so far (the first at once, the others when a group first needs them).
    workers: Vec<Worker>,
    /// [`GymOptions::workers`].
    max_workers: usize,
    /// The gymnasium id, as the SPEC request names it.
    gym_id: String,
    /// The first worker's description of the environment: every other worker's must be the same.
    spec_reply: Vec<u8>,
    timeout: Duration,
    python: String,
    lanes: Vec<Lane>,
    clock: u64,
    /// Set when a worker failed: every worker is stopped and every later request fails the same
    /// way at once.
    failed: Option<String>,
}

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}

fn f32s(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

/// Reads one reply frame (`u32` length, `u8` status, payload) into `reply`, returning the status.
/// The payload is read as it arrives, so a length the bridge does not back with bytes allocates
/// nothing beyond what it sent (a hostile length cannot make the trainer allocate 4 GiB).
fn read_reply(r: &mut impl std::io::Read, reply: &mut Vec<u8>) -> std::io::Result<u8> {
    let mut head = [0u8; 5];
    r.read_exact(&mut head)?;
    let n = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let Some(len) = n.checked_sub(1) else {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "a reply of length 0 (no status byte)",
        ));
    };
    reply.clear();
    std::io::Read::read_to_end(&mut std::io::Read::take(r, u64::from(len)), reply)?;
    if reply.len() != len as usize {
        return Err(std::io::ErrorKind::UnexpectedEof.into());
    }
    Ok(head[4])
}

/// The environment as the bridge describes it (the SPEC reply's JSON).
fn parse_spec(gym_id: &str, reply: &[u8], native_features: Option<Vec<String>>) -> Result<Spec, Error> {
    let v: serde_json::Value =
        serde_json::from_slice(reply).map_err(|e| Error::Bridge(format!("its description of {gym_id}: {e}")))?;
    let bounds = |key: &str, missing: f32| -> Result<Vec<f32>, Error> {
        v[key]
            .as_array()
            .ok_or_else(|| Error::Bridge(format!("its description of {gym_id}: no {key}")))
            .map(|a| a.iter().map(|x| x.as_f64().map_or(missing, |f| f as f32)).collect())
    };
    let (obs_low, obs_high) = (
        bounds("obs_low", f32::NEG_INFINITY)?,
        bounds("obs_high", f32::INFINITY)?,
    );
    let a = &v["action"];
    let actions = match a["discrete"].as_u64() {
        Some(n) => ActionSpace::Discrete(
            u32::try_from(n).map_err(|_| Error::Bridge(format!("{gym_id}: Discrete({n}) is too large")))?,
        ),
        None => {
            let side = |key: &str, missing: f32| -> Vec<f32> {
                a[key]
                    .as_array()
                    .map(|x| x.iter().map(|x| x.as_f64().map_or(missing, |f| f as f32)).collect())
                    .unwrap_or_default()
            };
            let (low, high) = (side("low", f32::NEG_INFINITY), side("high", f32::INFINITY));
            if low.iter().chain(&high).any(|x| !x.is_finite()) {
                return Err(Error::Bridge(format!(
                    "{gym_id}: action space Box({low:?}, {high:?}) is unbounded; DTPO-c's leaf means and RPO's clip need finite bounds"
                )));
            }
            ActionSpace::Box { low, high }
        }
    };
    // A reply of inconsistent sizes is refused here: later code divides by the action dimension
    // and zips the bounds.
    if obs_low.is_empty() || obs_low.len() != obs_high.len() {
        return Err(Error::Bridge(format!(
            "its description of {gym_id}: {} lower and {} upper observation bounds",
            obs_low.len(),
            obs_high.len()
        )));
    }
    match &actions {
        ActionSpace::Discrete(0) => {
            return Err(Error::Bridge(format!(
                "{gym_id}: action space Discrete(0) has no actions"
            )));
        }
        ActionSpace::Box { low, high } if low.is_empty() || low.len() != high.len() => {
            return Err(Error::Bridge(format!(
                "{gym_id}: action space Box({low:?}, {high:?}) has no dimensions or bounds of two sizes"
            )));
        }
        _ => {}
    }
    let max_episode_steps = v["max_episode_steps"]
        .as_u64()
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| {
            Error::Bridge(format!(
                "{gym_id}: no time limit (max_episode_steps); the trainer needs episodes that end"
            ))
        })?;
    let features = feature_names(gym_id, obs_low.len(), native_features);
    Ok(Spec {
        id: format!("{PREFIX}{gym_id}"),
        obs_low,
        obs_high,
        actions,
        max_episode_steps,
        reward_threshold: v["reward_threshold"].as_f64(),
        features,
        versions: format!(
            "gymnasium {} on Python {}",
            v["gymnasium"].as_str().unwrap_or("?"),
            v["python"].as_str().unwrap_or("?")
        ),
    })
}

/// The bridge's replies as the trainer reads them, from `stream` instead of a process: a SPEC
/// reply for `gym_id`, then RESET and STEP replies in turn for `lanes` environments of that
/// environment, until the stream ends. Returns the replies read; the first refused one is the
/// error. What the fuzz harness (`dtpo-fuzz`) drives; the trainer itself never calls it.
#[doc(hidden)]
pub fn read_replies(gym_id: &str, mut stream: &[u8], lanes: usize) -> Result<usize, Error> {
    let mut reply = Vec::new();
    let mut next = |reply: &mut Vec<u8>| -> Result<bool, Error> {
        if stream.is_empty() {
            return Ok(false);
        }
        match read_reply(&mut stream, reply).map_err(|e| Error::Bridge(e.to_string()))? {
            0 => Ok(true),
            _ => Err(Error::Bridge(String::from_utf8_lossy(reply).into_owned())),
        }
    };
    if !next(&mut reply)? {
        return Ok(0);
    }
    let spec = parse_spec(gym_id, &reply, None)?;
    let obs_dim = spec.obs_dim();
    let (mut read, mut obs) = (1, Vec::new());
    while next(&mut reply)? {
        // RESET (and REPLAY): one observation per lane; STEP: observations, rewards and flags.
        let step = read % 2 == 0;
        let want = lanes * (obs_dim * 4 + if step { 9 } else { 0 });
        check_len(&reply, want)?;
        obs.clear();
        obs.extend(f32s(&reply[..lanes * obs_dim * 4]));
        read += 1;
    }
    Ok(read)
}

fn check_len(reply: &[u8], want: usize) -> Result<(), Error> {
    if reply.len() == want {
        Ok(())
    } else {
        Err(Error::Bridge(format!(
            "answered {} bytes where {want} were due",
            reply.len()
        )))
    }
}

impl Worker {
    /// Starts `python -c SCRIPT` as worker `number` (1-based; `$DTPO_BRIDGE_WORKER` in its
    /// environment).
    fn spawn(python: &str, number: usize) -> Result<Self, Error> {
        let mut command = Command::new(python);
        // A process group of its own: a Ctrl-C at the terminal reaches the trainer alone, which
        // stops after its iteration's checkpoint (the bridge ends when its stdin closes).
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let mut child = command
            .arg("-c")
            .arg(SCRIPT)
            .env("DTPO_BRIDGE_WORKER", number.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                Error::Bridge(if e.kind() == std::io::ErrorKind::NotFound {
                    format!("{python} not found (set {PYTHON_VAR} to a Python with gymnasium)")
                } else {
                    format!("cannot start {python}: {e}")
                })
            })?;
        let (Some(stdin), Some(stdout), Some(stderr)) = (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(Error::Bridge(format!("{python}: no pipes")));
        };
        // Keep the last lines the bridge wrote to stderr (a traceback, gymnasium's warnings), to
        // say why it died; nothing of it reaches the user's terminal otherwise.
        let stderr_tail = Arc::new(Mutex::new(VecDeque::new()));
        let tail = Arc::clone(&stderr_tail);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                if t.len() == 20 {
                    t.pop_front();
                }
                t.push_back(line);
            }
        });
        Ok(Worker {
            child,
            stdin: Some(stdin),
            replies: FrameReader::new(stdout),
            answered: false,
            stderr_tail,
            lanes: 0,
            frame: Vec::new(),
            reply: Vec::new(),
        })
    }

    fn begin(&mut self, op: u8) {
        self.frame.clear();
        self.frame.extend_from_slice(&[0, 0, 0, 0, op]);
    }

    /// Writes the request in `frame` (its payload after the 5-byte header).
    fn send(&mut self) -> std::io::Result<()> {
        let len = u32::try_from(self.frame.len() - 4)
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "request too large"))?;
        self.frame[..4].copy_from_slice(&len.to_le_bytes());
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(std::io::ErrorKind::BrokenPipe.into());
        };
        stdin.write_all(&self.frame)?;
        stdin.flush()
    }

    /// How it went: its exit status (waited for half a second) and the last thing it wrote to
    /// stderr.
    fn death(&mut self, what: &str) -> String {
        let deadline = Instant::now() + Duration::from_millis(500);
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
                _ => break None,
            }
        };
        let how = match status {
            Some(s) => match s.code() {
                Some(c) => format!("exited with code {c}"),
                None => {
                    #[cfg(unix)]
                    {
                        use std::os::unix::process::ExitStatusExt as _;
                        format!("was killed by signal {}", s.signal().unwrap_or(0))
                    }
                    #[cfg(not(unix))]
                    {
                        "was killed".to_owned()
                    }
                }
            },
            None => format!("stopped answering ({what})"),
        };
        std::thread::sleep(Duration::from_millis(20));
        let last = self
            .stderr_tail
            .lock()
            .map(|t| t.iter().rev().find(|l| !l.trim().is_empty()).cloned())
            .unwrap_or_default();
        match last {
            Some(l) => format!("{how}: {}", l.trim()),
            None => how,
        }
    }

    /// Kills and reaps the process (nothing happens to one already reaped).
    fn stop(&mut self) {
        drop(self.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn op_name(op: Option<u8>) -> &'static str {
    match op {
        Some(SPEC) => "describe the environment",
        Some(RESET) => "reset",
        Some(STEP) => "step",
        _ => "replay",
    }
}

impl Bridge {
    /// Starts the first worker and reads the environment's description from it.
    fn spawn(gym_id: &str, options: &GymOptions, native_features: Option<Vec<String>>) -> Result<(Self, Spec), Error> {
        let python = python();
        let mut bridge = Bridge {
            workers: vec![Worker::spawn(&python, 1)?],
            max_workers: options.workers.max(1),
            gym_id: gym_id.to_owned(),
            spec_reply: Vec::new(),
            timeout: options.timeout,
            python,
            lanes: Vec::new(),
            clock: 0,
            failed: None,
        };
        let w = &mut bridge.workers[0];
        w.begin(SPEC);
        w.frame.extend_from_slice(gym_id.as_bytes());
        if let Err(e) = bridge.round(&[0]) {
            // The first worker's refusal (no gymnasium, an unknown id) is said as the bridge
            // says it: the plant's id is before it already.
            let w = &bridge.workers[0];
            return Err(if w.answered {
                Error::Bridge(String::from_utf8_lossy(&w.reply).into_owned())
            } else {
                e
            });
        }
        let spec = parse_spec(gym_id, &bridge.workers[0].reply, native_features)?;
        bridge.spec_reply = std::mem::take(&mut bridge.workers[0].reply);
        Ok((bridge, spec))
    }

    /// Worker `w` in an error: `gym:ID worker 2/2 (python3, pid 4242)`.
    fn name(&self, w: usize) -> String {
        format!(
            "{PREFIX}{} worker {}/{} ({}, pid {})",
            self.gym_id,
            w + 1,
            self.max_workers,
            self.python,
            self.workers[w].child.id()
        )
    }

    /// Stops every worker, failing the bridge with `why`.
    fn fail_all(&mut self, why: String) -> Error {
        self.stop_all();
        self.failed = Some(why.clone());
        Error::Bridge(why)
    }

    fn stop_all(&mut self) {
        for w in &mut self.workers {
            w.stop();
        }
    }

    /// Sends the request in each of `ws`'s frames, all of them before reading any reply, then
    /// reads the replies into their `reply`s. Any failure (a worker that died, stopped answering
    /// by its deadline, refused the request or answered nonsense) stops every worker and fails
    /// the bridge: the lanes' states are unknown after it.
    fn round(&mut self, ws: &[usize]) -> Result<(), Error> {
        if let Some(f) = &self.failed {
            return Err(Error::Bridge(f.clone()));
        }
        let mut deadlines = Vec::with_capacity(ws.len());
        for &w in ws {
            let worker = &mut self.workers[w];
            let timeout = if worker.answered {
                self.timeout
            } else {
                self.timeout.max(STARTUP_TIMEOUT)
            };
            if let Err(e) = worker.send() {
                let why = format!("{} {}", self.name(w), self.workers[w].death(&e.to_string()));
                return Err(self.fail_all(why));
            }
            deadlines.push((Instant::now() + timeout, timeout));
        }
        for (&w, &(deadline, timeout)) in ws.iter().zip(&deadlines) {
            let worker = &mut self.workers[w];
            let result = worker.replies.recv_by(deadline, &mut worker.reply);
            worker.answered |= result.is_ok();
            let why = match result {
                Ok(0) => continue,
                Ok(_) => format!("{}: {}", self.name(w), String::from_utf8_lossy(&self.workers[w].reply)),
                Err(RecvError::Io(e)) => format!("{} {}", self.name(w), self.workers[w].death(&e.to_string())),
                Err(RecvError::Timeout) => format!(
                    "{} did not answer a {} request within {} (--bridge-timeout); stopped every worker",
                    self.name(w),
                    op_name(self.workers[w].frame.get(4).copied()),
                    seconds(timeout)
                ),
            };
            return Err(self.fail_all(why));
        }
        Ok(())
    }

    /// Worker `w`'s reply is `want` bytes long, or the bridge fails.
    fn check_len(&mut self, w: usize, want: usize) -> Result<(), Error> {
        match check_len(&self.workers[w].reply, want) {
            Ok(()) => Ok(()),
            Err(Error::Bridge(e)) => {
                let why = format!(
                    "{} {e} to a {} request",
                    self.name(w),
                    op_name(self.workers[w].frame.get(4).copied())
                );
                Err(self.fail_all(why))
            }
            Err(e) => Err(e),
        }
    }

    /// Starts workers up to `n` (at most [`GymOptions::workers`]), all describing the same
    /// environment as the first.
    fn grow(&mut self, n: usize) -> Result<(), Error> {
        let want = n.min(self.max_workers);
        if self.workers.len() >= want {
            return Ok(());
        }
        if let Some(f) = &self.failed {
            return Err(Error::Bridge(f.clone()));
        }
        let first = self.workers.len();
        for k in first..want {
            match Worker::spawn(&self.python, k + 1) {
                Ok(w) => self.workers.push(w),
                Err(Error::Bridge(e)) => {
                    let why = format!("{PREFIX}{} worker {}/{}: {e}", self.gym_id, k + 1, self.max_workers);
                    return Err(self.fail_all(why));
                }
                Err(e) => return Err(e),
            }
            let w = &mut self.workers[k];
            w.begin(SPEC);
            w.frame.extend_from_slice(self.gym_id.as_bytes());
        }
        let new: Vec<usize> = (first..want).collect();
        self.round(&new)?;
        for k in new {
            if self.workers[k].reply != self.spec_reply {
                let why = format!(
                    "{} describes the environment otherwise than worker 1: {}",
                    self.name(k),
                    String::from_utf8_lossy(&self.workers[k].reply)
                );
                return Err(self.fail_all(why));
            }
        }
        Ok(())
    }

    /// A free lane: one already in `want` (on a worker whose `load` is below `cap`), else one on
    /// the least loaded worker, holding nothing useful, or the least recently used there, or a
    /// new one there. Returns it and whether it is in `want`.
    fn acquire(&mut self, want: Option<&GymState>, load: &mut [usize], cap: usize) -> (u32, bool) {
        self.clock += 1;
        let found = want.and_then(|w| {
            self.lanes
                .iter()
                .position(|l| !l.busy && load[l.worker] < cap && l.log.as_ref() == Some(w))
        });
        let (i, ready) = match found {
            Some(i) => (i, true),
            None => {
                let worker = (0..load.len()).min_by_key(|&w| load[w]).unwrap_or(0);
                let free = || {
                    self.lanes
                        .iter()
                        .enumerate()
                        .filter(move |(_, l)| !l.busy && l.worker == worker)
                };
                let pick = free()
                    .find(|(_, l)| l.log.is_none())
                    .or_else(|| free().min_by_key(|(_, l)| l.last_used))
                    .map(|(i, _)| i);
                let i = pick.unwrap_or_else(|| {
                    let w = &mut self.workers[worker];
                    self.lanes.push(Lane {
                        worker,
                        local: w.lanes,
                        log: None,
                        obs: Vec::new(),
                        busy: false,
                        last_used: 0,
                    });
                    w.lanes += 1;
                    self.lanes.len() - 1
                });
                (i, false)
            }
        };
        let lane = &mut self.lanes[i];
        lane.busy = true;
        lane.last_used = self.clock;
        load[lane.worker] += 1;
        (i as u32, ready)
    }

    /// Gives `h`'s lane back, with the state it is in.
    fn release(&mut self, h: &mut Handle) {
        if let Some(i) = h.lane.take()
            && let Some(lane) = self.lanes.get_mut(i as usize)
        {
            lane.busy = false;
            lane.log = (!h.ended).then(|| h.log.clone());
            lane.obs.clone_from(&h.obs);
        }
    }

    /// The worker and the index in it of `h`'s lane.
    fn place(&self, h: &Handle) -> (usize, u32) {
        let lane = &self.lanes[h.lane.unwrap_or(0) as usize];
        (lane.worker, lane.local)
    }

    /// `which`'s positions (indices into `which`) per worker, in order.
    fn split(&self, hs: &[Handle], which: &[usize]) -> Vec<Vec<usize>> {
        let mut parts = vec![Vec::new(); self.workers.len()];
        for (j, &k) in which.iter().enumerate() {
            parts[self.place(&hs[k]).0].push(j);
        }
        parts
    }

    /// The load of a group: how many of `which` already hold a lane on each worker.
    fn load(&self, hs: &[Handle], which: &[usize]) -> Vec<usize> {
        let mut load = vec![0; self.workers.len()];
        for &k in which {
            if hs[k].lane.is_some() {
                load[self.place(&hs[k]).0] += 1;
            }
        }
        load
    }

    /// Gives every handle in `which` a lane in its state: found free, or replayed (one message
    /// per worker for all that need it). A group of several handles is spread evenly over the
    /// workers (started here if need be); one handle alone goes to a lane in its state, or to
    /// the first worker.
    fn ready(&mut self, hs: &mut [Handle], which: &[usize], act_dim: usize, obs_dim: usize) -> Result<(), Error> {
        if which.iter().all(|&k| hs[k].lane.is_some()) {
            return Ok(());
        }
        if which.len() > 1 {
            self.grow(which.len())?;
        }
        let mut load = self.load(hs, which);
        let cap = which.len().div_ceil(self.workers.len());
        let mut replay = Vec::new();
        for &k in which {
            if hs[k].lane.is_some() {
                continue;
            }
            if hs[k].ended {
                return Err(Error::Plant("a finished episode was stepped without a reset".into()));
            }
            let (lane, ready) = self.acquire(Some(&hs[k].log), &mut load, cap);
            hs[k].lane = Some(lane);
            if ready {
                hs[k].obs.clone_from(&self.lanes[lane as usize].obs);
            } else {
                replay.push(k);
            }
        }
        if replay.is_empty() {
            return Ok(());
        }
        let parts = self.split(hs, &replay);
        let ws: Vec<usize> = (0..parts.len()).filter(|&w| !parts[w].is_empty()).collect();
        for &w in &ws {
            let mut frame = std::mem::take(&mut self.workers[w].frame);
            frame.clear();
            frame.extend_from_slice(&[0, 0, 0, 0, REPLAY]);
            put_u32(&mut frame, parts[w].len() as u32);
            for &j in &parts[w] {
                let h = &hs[replay[j]];
                put_u32(&mut frame, self.place(h).1);
                frame.extend_from_slice(&h.log.seed.to_le_bytes());
                put_u32(&mut frame, (h.log.actions.len() / act_dim) as u32);
            }
            for &j in &parts[w] {
                for a in &hs[replay[j]].log.actions {
                    frame.extend_from_slice(&a.to_le_bytes());
                }
            }
            self.workers[w].frame = frame;
        }
        self.round(&ws)?;
        for &w in &ws {
            self.check_len(w, parts[w].len() * obs_dim * 4)?;
            for (row, &j) in self.workers[w].reply.chunks_exact(obs_dim * 4).zip(&parts[w]) {
                let h = &mut hs[replay[j]];
                h.obs.clear();
                h.obs.extend(f32s(row));
            }
        }
        Ok(())
    }

    fn reset(&mut self, hs: &mut [Handle], which: &[usize], seeds: &[u64], obs_dim: usize) -> Result<(), Error> {
        let mut load = self.load(hs, which);
        let cap = which.len().div_ceil(self.workers.len());
        for &k in which {
            if hs[k].lane.is_none() {
                hs[k].lane = Some(self.acquire(None, &mut load, cap).0);
            }
        }
        let parts = self.split(hs, which);
        let ws: Vec<usize> = (0..parts.len()).filter(|&w| !parts[w].is_empty()).collect();
        for &w in &ws {
            let mut frame = std::mem::take(&mut self.workers[w].frame);
            frame.clear();
            frame.extend_from_slice(&[0, 0, 0, 0, RESET]);
            put_u32(&mut frame, parts[w].len() as u32);
            for &j in &parts[w] {
                put_u32(&mut frame, self.place(&hs[which[j]]).1);
                frame.extend_from_slice(&seeds[j].to_le_bytes());
            }
            self.workers[w].frame = frame;
        }
        self.round(&ws)?;
        for &w in &ws {
            self.check_len(w, parts[w].len() * obs_dim * 4)?;
            for (row, &j) in self.workers[w].reply.chunks_exact(obs_dim * 4).zip(&parts[w]) {
                let h = &mut hs[which[j]];
                h.log.seed = seeds[j];
                h.log.actions.clear();
                h.ended = false;
                h.obs.clear();
                h.obs.extend(f32s(row));
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        hs: &mut [Handle],
        which: &[usize],
        actions: &[f32],
        act_dim: usize,
        obs_dim: usize,
        obs: &mut [f32],
        out: &mut [Transition],
    ) -> Result<(), Error> {
        self.ready(hs, which, act_dim, obs_dim)?;
        let parts = self.split(hs, which);
        let ws: Vec<usize> = (0..parts.len()).filter(|&w| !parts[w].is_empty()).collect();
        for &w in &ws {
            let mut frame = std::mem::take(&mut self.workers[w].frame);
            frame.clear();
            frame.extend_from_slice(&[0, 0, 0, 0, STEP]);
            put_u32(&mut frame, parts[w].len() as u32);
            for &j in &parts[w] {
                put_u32(&mut frame, self.place(&hs[which[j]]).1);
            }
            for &j in &parts[w] {
                for a in &actions[j * act_dim..(j + 1) * act_dim] {
                    frame.extend_from_slice(&a.to_le_bytes());
                }
            }
            self.workers[w].frame = frame;
        }
        self.round(&ws)?;
        for &w in &ws {
            let n = parts[w].len();
            self.check_len(w, n * (obs_dim * 4 + 9))?;
            let reply = &self.workers[w].reply;
            let (rows, rest) = reply.split_at(n * obs_dim * 4);
            let (rewards, flags) = rest.split_at(n * 8);
            for (i, &j) in parts[w].iter().enumerate() {
                let h = &mut hs[which[j]];
                h.log
                    .actions
                    .extend_from_slice(&actions[j * act_dim..(j + 1) * act_dim]);
                h.obs.clear();
                h.obs.extend(f32s(&rows[i * obs_dim * 4..(i + 1) * obs_dim * 4]));
                obs[j * obs_dim..(j + 1) * obs_dim].copy_from_slice(&h.obs);
                let r = &rewards[i * 8..(i + 1) * 8];
                let reward = f64::from_le_bytes([r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]]);
                let t = Transition {
                    reward,
                    terminated: flags[i] & 1 != 0,
                    truncated: flags[i] & 2 != 0,
                };
                h.ended = t.done();
                out[j] = t;
            }
        }
        Ok(())
    }

    /// The workers' process ids, in order.
    fn pids(&self) -> Vec<u32> {
        self.workers.iter().map(|w| w.child.id()).collect()
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // Closing stdin ends each worker's read loop; those still running after a second are
        // killed. Every one is reaped.
        for w in &mut self.workers {
            drop(w.stdin.take());
        }
        let deadline = Instant::now() + Duration::from_secs(1);
        for w in &mut self.workers {
            loop {
                match w.child.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                    Ok(None) => {
                        w.stop();
                        break;
                    }
                }
            }
        }
    }
}
fn lock(bridge: &Mutex<Bridge>) -> MutexGuard<'_, Bridge> {
    bridge.lock().unwrap_or_else(|e| e.into_inner())
}

fn fail(why: impl std::fmt::Display) -> ! {
    crate::sim::failure::fail(why.to_string())
}

/// A gymnasium environment in the bridge, as a [`Plant`].
#[derive(Debug)]
pub struct GymPlant {
    bridge: Arc<Mutex<Bridge>>,
    spec: Arc<Spec>,
    h: Handle,
}

impl GymPlant {
    /// Starts a bridge for `id` (`gym:ID`, or a bare gymnasium id) and reads the environment's
    /// spaces; the plant starts in `reset(seed=0)`. `native_features` are the feature names of
    /// the native port of the same environment, if there is one. The bridge has the
    /// process-wide deadline and the environment's default workers
    /// ([`GymOptions::for_env`]).
    pub fn spawn(id: &str, native_features: Option<Vec<String>>) -> Result<Self, Error> {
        Self::spawn_with(id, native_features, &GymOptions::for_env(gym_id(id).unwrap_or(id)))
    }

    /// [`GymPlant::spawn`] with `options` (the request deadline, the worker processes) instead of
    /// the process-wide defaults.
    pub fn spawn_with(id: &str, native_features: Option<Vec<String>>, options: &GymOptions) -> Result<Self, Error> {
        let gym = gym_id(id).unwrap_or(id);
        let (bridge, spec) = Bridge::spawn(gym, options, native_features)?;
        let h = Handle {
            log: GymState::default(),
            obs: vec![0.0; spec.obs_dim()],
            lane: None,
            ended: false,
        };
        let mut plant = GymPlant {
            bridge: Arc::new(Mutex::new(bridge)),
            spec: Arc::new(spec),
            h,
        };
        let (act_dim, obs_dim) = (plant.spec.act_dim(), plant.spec.obs_dim());
        lock(&plant.bridge).ready(std::slice::from_mut(&mut plant.h), &[0], act_dim, obs_dim)?;
        Ok(plant)
    }

    /// Spawns a bridge for `id`, boxed.
    pub fn boxed(id: &str, native_features: Option<Vec<String>>) -> Result<Box<dyn Plant>, Error> {
        Self::spawn(id, native_features).map(|p| Box::new(p) as Box<dyn Plant>)
    }

    /// "gymnasium X on Python Y", as the bridge reported.
    pub fn versions(&self) -> &str {
        &self.spec.versions
    }

    /// The process ids of the bridge's workers started so far, in order (for tests that kill
    /// one).
    #[doc(hidden)]
    pub fn worker_pids(&self) -> Vec<u32> {
        lock(&self.bridge).pids()
    }

    fn decode(&self, state: &PlantState) -> Result<GymState, Error> {
        let log: GymState = state.decode()?;
        let dim = self.spec.act_dim();
        let steps = log.actions.len() / dim;
        if !log.actions.len().is_multiple_of(dim) || steps != state.elapsed as usize {
            return Err(Error::Plant(format!(
                "{} action values for {} steps of {dim}-dimensional actions",
                log.actions.len(),
                state.elapsed
            )));
        }
        if state.elapsed > self.spec.max_episode_steps {
            return Err(Error::Plant(format!(
                "{} steps into an episode of at most {}",
                state.elapsed, self.spec.max_episode_steps
            )));
        }
        Ok(log)
    }
}

/// A reset seed from the trainer's stream (gymnasium takes any non-negative integer).
fn draw_seed(rng: &mut TrainRng) -> u64 {
    rng.next_u64() >> 1
}

impl Plant for GymPlant {
    fn id(&self) -> String {
        self.spec.id.clone()
    }

    fn features(&self) -> Vec<String> {
        self.spec.features.clone()
    }

    fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
    }

    fn action_space(&self) -> ActionSpace<Vec<f32>> {
        self.spec.actions.clone()
    }

    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        (self.spec.obs_low.clone(), self.spec.obs_high.clone())
    }

    fn max_episode_steps(&self) -> u32 {
        self.spec.max_episode_steps
    }

    fn reward_threshold(&self) -> Option<f64> {
        self.spec.reward_threshold
    }

    fn reset(&mut self, rng: &mut TrainRng, obs: &mut [f32]) {
        let seed = draw_seed(rng);
        let obs_dim = self.spec.obs_dim();
        lock(&self.bridge)
            .reset(std::slice::from_mut(&mut self.h), &[0], &[seed], obs_dim)
            .unwrap_or_else(|e| fail(e));
        obs.copy_from_slice(&self.h.obs);
    }

    fn save(&self) -> PlantState {
        PlantState::encode(&self.h.log, (self.h.log.actions.len() / self.spec.act_dim()) as u32)
    }

    fn restore(&mut self, state: &PlantState) -> Result<(), Error> {
        let log = self.decode(state)?;
        if self.h.lane.is_some() && !self.h.ended && self.h.log == log {
            return Ok(());
        }
        let (act_dim, obs_dim) = (self.spec.act_dim(), self.spec.obs_dim());
        let mut b = lock(&self.bridge);
        b.release(&mut self.h);
        self.h.log = log;
        self.h.ended = false;
        b.ready(std::slice::from_mut(&mut self.h), &[0], act_dim, obs_dim)
    }

    fn observation(&self, obs: &mut [f32]) {
        obs.copy_from_slice(&self.h.obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Transition {
        let (act_dim, obs_dim) = (self.spec.act_dim(), self.spec.obs_dim());
        let mut out = [Transition {
            reward: 0.0,
            terminated: false,
            truncated: false,
        }];
        lock(&self.bridge)
            .step(
                std::slice::from_mut(&mut self.h),
                &[0],
                action,
                act_dim,
                obs_dim,
                obs,
                &mut out,
            )
            .unwrap_or_else(|e| fail(e));
        out[0]
    }

    /// A start state: a reset seed (`7`), or `{"seed": 7, "actions": [...]}`.
    fn state_from_json(&self, value: &serde_json::Value) -> Result<PlantState, Error> {
        let log = match value.as_u64() {
            Some(seed) => GymState {
                seed,
                actions: Vec::new(),
            },
            None => serde_json::from_value(value.clone()).map_err(|e| {
                Error::Plant(format!(
                    "{e}; a start state is a reset seed, or {{\"seed\": …, \"actions\": […]}}"
                ))
            })?,
        };
        let dim = self.spec.act_dim();
        let state = PlantState::encode(&log, (log.actions.len() / dim) as u32);
        self.decode(&state)?;
        Ok(state)
    }

    fn lockstep(&self, states: &[PlantState]) -> Option<Box<dyn Lockstep>> {
        let mut hs = states
            .iter()
            .map(|s| {
                let log = self
                    .decode(s)
                    .unwrap_or_else(|e| fail(format!("{}: {e}", self.spec.id)));
                Handle {
                    log,
                    obs: vec![0.0; self.spec.obs_dim()],
                    lane: None,
                    ended: false,
                }
            })
            .collect::<Vec<_>>();
        let which: Vec<usize> = (0..hs.len()).collect();
        lock(&self.bridge)
            .ready(&mut hs, &which, self.spec.act_dim(), self.spec.obs_dim())
            .unwrap_or_else(|e| fail(e));
        Some(Box::new(GymLockstep {
            bridge: Arc::clone(&self.bridge),
            spec: Arc::clone(&self.spec),
            hs,
            seeds: Vec::new(),
        }))
    }

    fn clone_box(&self) -> Box<dyn Plant> {
        Box::new(GymPlant {
            bridge: Arc::clone(&self.bridge),
            spec: Arc::clone(&self.spec),
            h: Handle {
                lane: None,
                ..self.h.clone()
            },
        })
    }
}

impl Drop for GymPlant {
    fn drop(&mut self) {
        lock(&self.bridge).release(&mut self.h);
    }
}

/// Many lanes of one bridge, stepped by one message per call.
#[derive(Debug)]
struct GymLockstep {
    bridge: Arc<Mutex<Bridge>>,
    spec: Arc<Spec>,
    hs: Vec<Handle>,
    seeds: Vec<u64>,
}

impl Lockstep for GymLockstep {
    fn len(&self) -> usize {
        self.hs.len()
    }

    fn observation(&self, i: usize, obs: &mut [f32]) {
        obs.copy_from_slice(&self.hs[i].obs);
    }

    fn step(&mut self, which: &[usize], actions: &[f32], obs: &mut [f32], out: &mut [Transition]) {
        let (act_dim, obs_dim) = (self.spec.act_dim(), self.spec.obs_dim());
        lock(&self.bridge)
            .step(&mut self.hs, which, actions, act_dim, obs_dim, obs, out)
            .unwrap_or_else(|e| fail(e));
    }

    fn reset(&mut self, which: &[usize], rng: &mut TrainRng, obs: &mut [f32]) {
        self.seeds.clear();
        self.seeds.extend(which.iter().map(|_| draw_seed(rng)));
        let obs_dim = self.spec.obs_dim();
        lock(&self.bridge)
            .reset(&mut self.hs, which, &self.seeds, obs_dim)
            .unwrap_or_else(|e| fail(e));
        for (j, &k) in which.iter().enumerate() {
            obs[j * obs_dim..(j + 1) * obs_dim].copy_from_slice(&self.hs[k].obs);
        }
    }

    fn save(&self, i: usize) -> PlantState {
        let log = &self.hs[i].log;
        PlantState::encode(log, (log.actions.len() / self.spec.act_dim()) as u32)
    }
}

impl Drop for GymLockstep {
    fn drop(&mut self) {
        let mut b = lock(&self.bridge);
        for h in &mut self.hs {
            b.release(h);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CARTPOLE: &str = r#"{"obs_low": [-4.8, null, -0.42, null], "obs_high": [4.8, null, 0.42, null],
        "action": {"discrete": 2}, "max_episode_steps": 500, "reward_threshold": 475.0,
        "gymnasium": "1.4.0", "python": "3.12"}"#;

    #[test]
    fn a_spec_of_inconsistent_sizes_is_refused_not_divided_by() {
        let spec = parse_spec("CartPole-v1", CARTPOLE.as_bytes(), None).unwrap();
        assert_eq!((spec.obs_dim(), spec.act_dim()), (4, 1));
        // A Box of no dimensions used to reach a division by zero in the first replay.
        for (bad, why) in [
            (
                CARTPOLE.replace(r#""discrete": 2"#, r#""low": [], "high": []"#),
                "no dimensions",
            ),
            (
                CARTPOLE.replace(r#""discrete": 2"#, r#""low": [-1], "high": [1, 2]"#),
                "two sizes",
            ),
            (CARTPOLE.replace(r#""discrete": 2"#, r#""discrete": 0"#), "no actions"),
            (
                CARTPOLE.replace("[4.8, null, 0.42, null]", "[4.8]"),
                "4 lower and 1 upper",
            ),
            (
                CARTPOLE
                    .replace("[-4.8, null, -0.42, null]", "[]")
                    .replace("[4.8, null, 0.42, null]", "[]"),
                "0 lower",
            ),
        ] {
            let e = parse_spec("CartPole-v1", bad.as_bytes(), None).unwrap_err().to_string();
            assert!(e.contains(why), "{e}");
        }
    }

    #[test]
    fn a_reply_length_allocates_only_what_arrives() {
        let mut reply = Vec::new();
        // 4 GiB announced, 3 bytes sent: an error, and no 4 GiB buffer.
        let mut r: &[u8] = &[0xff, 0xff, 0xff, 0xff, 0, 1, 2, 3];
        let e = read_reply(&mut r, &mut reply).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::UnexpectedEof);
        assert!(reply.capacity() < 1 << 20, "{}", reply.capacity());
        let mut r: &[u8] = &[0, 0, 0, 0, 0];
        assert_eq!(
            read_reply(&mut r, &mut reply).unwrap_err().kind(),
            std::io::ErrorKind::InvalidData
        );
        let mut r: &[u8] = &[3, 0, 0, 0, 1, b'n', b'o'];
        assert_eq!(read_reply(&mut r, &mut reply).unwrap(), 1);
        assert_eq!(reply, b"no");
    }

    #[test]
    fn replies_read_from_a_stream_are_checked_as_the_bridge_checks_them() {
        let frame = |status: u8, payload: &[u8]| {
            let mut f = ((payload.len() + 1) as u32).to_le_bytes().to_vec();
            f.push(status);
            f.extend_from_slice(payload);
            f
        };
        let mut stream = frame(0, CARTPOLE.as_bytes());
        stream.extend(frame(0, &[0u8; 2 * 16]));
        stream.extend(frame(0, &[0u8; 2 * (16 + 9)]));
        assert_eq!(read_replies("CartPole-v1", &stream, 2).unwrap(), 3);
        stream.extend(frame(0, &[0u8; 7]));
        let e = read_replies("CartPole-v1", &stream, 2).unwrap_err().to_string();
        assert!(e.contains("gymnasium bridge") && e.contains("7 bytes"), "{e}");
        assert_eq!(
            read_replies("CartPole-v1", &frame(1, b"boom"), 2)
                .unwrap_err()
                .to_string(),
            "gymnasium bridge: boom"
        );
    }
}
