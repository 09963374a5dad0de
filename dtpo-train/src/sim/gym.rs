//! Any gymnasium environment as a [`Plant`], stepped in a Python subprocess (`--env gym:ID`).
//!
//! The trainer starts `bridge/gym_bridge.py` (compiled into the binary, run with
//! `$DTPO_PYTHON`, else `python3`) and speaks a compact binary protocol with it over its stdin
//! and stdout; the protocol is described at the top of that file. One process serves every
//! copy of a plant: each copy ([`Plant::clone_box`]) borrows a *lane* (one `gymnasium.make`
//! environment in the bridge) while it runs, and [`Plant::lockstep`] steps many lanes per
//! message, so that rollouts and evaluations pay for the pipe once per step of all their
//! environments rather than once per environment step.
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
//! does not answer in time is killed and fails the same way ([`crate::sim::deadline`]).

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

/// The bridge process and its lanes.
#[derive(Debug)]
struct Bridge {
    child: Child,
    /// `None` once closed (on drop).
    stdin: Option<ChildStdin>,
    /// The replies, each waited for at most `timeout`.
    replies: FrameReader<ChildStdout>,
    timeout: Duration,
    /// A reply has come (the first request is allowed [`STARTUP_TIMEOUT`] at least).
    answered: bool,
    stderr_tail: Arc<Mutex<VecDeque<String>>>,
    python: String,
    lanes: Vec<Lane>,
    clock: u64,
    /// Set when the process failed: every later request fails the same way at once.
    failed: Option<String>,
    frame: Vec<u8>,
    reply: Vec<u8>,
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

impl Bridge {
    fn spawn(options: &GymOptions) -> Result<Self, Error> {
        let python = python();
        let mut command = Command::new(&python);
        // A process group of its own: a Ctrl-C at the terminal reaches the trainer alone, which
        // stops after its iteration's checkpoint (the bridge ends when its stdin closes).
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut command, 0);
        let mut child = command
            .arg("-c")
            .arg(SCRIPT)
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
        Ok(Bridge {
            child,
            stdin: Some(stdin),
            replies: FrameReader::new(stdout),
            timeout: options.timeout,
            answered: false,
            stderr_tail,
            python,
            lanes: Vec::new(),
            clock: 0,
            failed: None,
            frame: Vec::new(),
            reply: Vec::new(),
        })
    }

    /// Why the process is gone: its exit status and the last thing it wrote to stderr.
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
            Some(l) => format!("{} {how}: {}", self.python, l.trim()),
            None => format!("{} {how}", self.python),
        }
    }

    /// Sends one request (the payload is in `self.frame` after its 5-byte header) and reads the
    /// reply into `self.reply`.
    fn call(&mut self) -> Result<(), Error> {
        if let Some(f) = &self.failed {
            return Err(Error::Bridge(f.clone()));
        }
        let len = u32::try_from(self.frame.len() - 4).map_err(|_| Error::Bridge("request too large".to_owned()))?;
        self.frame[..4].copy_from_slice(&len.to_le_bytes());
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(Error::Bridge("closed".into()));
        };
        let timeout = if self.answered {
            self.timeout
        } else {
            self.timeout.max(STARTUP_TIMEOUT)
        };
        let result = match stdin.write_all(&self.frame).and_then(|()| stdin.flush()) {
            Ok(()) => self.replies.recv(timeout, &mut self.reply),
            Err(e) => Err(RecvError::Io(e)),
        };
        self.answered |= result.is_ok();
        match result {
            Ok(0) => Ok(()),
            Ok(_) => Err(Error::Bridge(String::from_utf8_lossy(&self.reply).into_owned())),
            Err(RecvError::Io(e)) => {
                let why = self.death(&e.to_string());
                self.failed = Some(why.clone());
                Err(Error::Bridge(why))
            }
            Err(RecvError::Timeout) => {
                let _ = self.child.kill();
                let _ = self.child.wait();
                let op = match self.frame.get(4) {
                    Some(&SPEC) => "describe the environment",
                    Some(&RESET) => "reset",
                    Some(&STEP) => "step",
                    _ => "replay",
                };
                let why = format!(
                    "{} did not answer a {op} request within {} (--bridge-timeout); stopped it",
                    self.python,
                    seconds(timeout)
                );
                self.failed = Some(why.clone());
                Err(Error::Bridge(why))
            }
        }
    }

    fn begin(&mut self, op: u8) {
        self.frame.clear();
        self.frame.extend_from_slice(&[0, 0, 0, 0, op]);
    }

    fn spec(&mut self, gym_id: &str, native_features: Option<Vec<String>>) -> Result<Spec, Error> {
        self.begin(SPEC);
        self.frame.extend_from_slice(gym_id.as_bytes());
        self.call()?;
        parse_spec(gym_id, &self.reply, native_features)
    }

    /// A free lane, preferring one already in `want`, then one holding nothing useful, then the
    /// least recently used; a new one when all are busy. Returns it and whether it is in `want`.
    fn acquire(&mut self, want: Option<&GymState>) -> (u32, bool) {
        self.clock += 1;
        let free = || self.lanes.iter().enumerate().filter(|(_, l)| !l.busy);
        let pick = want
            .and_then(|w| free().find(|(_, l)| l.log.as_ref() == Some(w)).map(|(i, _)| (i, true)))
            .or_else(|| free().find(|(_, l)| l.log.is_none()).map(|(i, _)| (i, false)))
            .or_else(|| free().min_by_key(|(_, l)| l.last_used).map(|(i, _)| (i, false)));
        let (i, ready) = pick.unwrap_or_else(|| {
            self.lanes.push(Lane {
                log: None,
                obs: Vec::new(),
                busy: false,
                last_used: 0,
            });
            (self.lanes.len() - 1, false)
        });
        let lane = &mut self.lanes[i];
        lane.busy = true;
        lane.last_used = self.clock;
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

    /// Gives every handle in `which` a lane in its state: found free, or replayed (one message
    /// for all that need it).
    fn ready(&mut self, hs: &mut [Handle], which: &[usize], act_dim: usize, obs_dim: usize) -> Result<(), Error> {
        let mut replay = Vec::new();
        for &k in which {
            if hs[k].lane.is_some() {
                continue;
            }
            if hs[k].ended {
                return Err(Error::Plant("a finished episode was stepped without a reset".into()));
            }
            let (lane, ready) = self.acquire(Some(&hs[k].log));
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
        self.begin(REPLAY);
        put_u32(&mut self.frame, replay.len() as u32);
        for &k in &replay {
            let h = &hs[k];
            put_u32(&mut self.frame, h.lane.unwrap_or(0));
            self.frame.extend_from_slice(&h.log.seed.to_le_bytes());
            put_u32(&mut self.frame, (h.log.actions.len() / act_dim) as u32);
        }
        for &k in &replay {
            for a in &hs[k].log.actions {
                self.frame.extend_from_slice(&a.to_le_bytes());
            }
        }
        self.call()?;
        self.check_len(replay.len() * obs_dim * 4)?;
        for (row, &k) in self.reply.chunks_exact(obs_dim * 4).zip(&replay) {
            hs[k].obs.clear();
            hs[k].obs.extend(f32s(row));
        }
        Ok(())
    }

    fn check_len(&self, want: usize) -> Result<(), Error> {
        check_len(&self.reply, want)
    }

    fn reset(&mut self, hs: &mut [Handle], which: &[usize], seeds: &[u64], obs_dim: usize) -> Result<(), Error> {
        for &k in which {
            if hs[k].lane.is_none() {
                hs[k].lane = Some(self.acquire(None).0);
            }
        }
        self.begin(RESET);
        put_u32(&mut self.frame, which.len() as u32);
        for (&k, seed) in which.iter().zip(seeds) {
            put_u32(&mut self.frame, hs[k].lane.unwrap_or(0));
            self.frame.extend_from_slice(&seed.to_le_bytes());
        }
        self.call()?;
        self.check_len(which.len() * obs_dim * 4)?;
        for ((row, &k), &seed) in self.reply.chunks_exact(obs_dim * 4).zip(which).zip(seeds) {
            let h = &mut hs[k];
            h.log.seed = seed;
            h.log.actions.clear();
            h.ended = false;
            h.obs.clear();
            h.obs.extend(f32s(row));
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
        self.begin(STEP);
        put_u32(&mut self.frame, which.len() as u32);
        for &k in which {
            put_u32(&mut self.frame, hs[k].lane.unwrap_or(0));
        }
        for a in &actions[..which.len() * act_dim] {
            self.frame.extend_from_slice(&a.to_le_bytes());
        }
        self.call()?;
        let n = which.len();
        self.check_len(n * (obs_dim * 4 + 9))?;
        let (rows, rest) = self.reply.split_at(n * obs_dim * 4);
        let (rewards, flags) = rest.split_at(n * 8);
        for (j, &k) in which.iter().enumerate() {
            let h = &mut hs[k];
            h.log
                .actions
                .extend_from_slice(&actions[j * act_dim..(j + 1) * act_dim]);
            h.obs.clear();
            h.obs.extend(f32s(&rows[j * obs_dim * 4..(j + 1) * obs_dim * 4]));
            obs[j * obs_dim..(j + 1) * obs_dim].copy_from_slice(&h.obs);
            let r = &rewards[j * 8..(j + 1) * 8];
            let reward = f64::from_le_bytes([r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]]);
            let t = Transition {
                reward,
                terminated: flags[j] & 1 != 0,
                truncated: flags[j] & 2 != 0,
            };
            h.ended = t.done();
            out[j] = t;
        }
        Ok(())
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // Closing stdin ends the bridge's read loop; kill it if it does not go in a second.
        drop(self.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(1);
        loop {
            match self.child.try_wait() {
                Ok(Some(_)) | Err(_) => return,
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                Ok(None) => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    return;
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
    /// the native port of the same environment, if there is one.
    pub fn spawn(id: &str, native_features: Option<Vec<String>>) -> Result<Self, Error> {
        Self::spawn_with(id, native_features, &GymOptions::default())
    }

    /// [`GymPlant::spawn`] with `options` (the request deadline) instead of the process-wide
    /// defaults.
    pub fn spawn_with(id: &str, native_features: Option<Vec<String>>, options: &GymOptions) -> Result<Self, Error> {
        let gym = gym_id(id).unwrap_or(id);
        let mut bridge = Bridge::spawn(options)?;
        let spec = bridge.spec(gym, native_features)?;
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
