//! The readers of outside bytes, each with its valid seed inputs, how an input is read, and the
//! allocation bound it is held to.

use crate::mutate::{self, FuzzRng, Kind};
use dtpo_core::blob;
use dtpo_core::env::{Acrobot, CartPole, Env, MountainCar, MountainCarContinuous, Pendulum};
use dtpo_core::format::{ObsEncoding, ReadOptions, TreeDocument, read_tree_json};
use dtpo_core::wire::{self, ActuatorFrame, Chunk, Commands, FrameReader, MAX_FRAME, SensorFrame, Sensors, Status};
use dtpo_train::algo::baselines::{BaselineConfig, BaselineTrainer, Normalize};
use dtpo_train::algo::dtpo::{Checkpoint, Trainer};
use dtpo_train::config::{Algo, Preset, TrainConfig};
use dtpo_train::sim::gym;
use dtpo_train::sim::registry;
use dtpo_train::store::{artifacts, checkpoint_file, run};
use dtpo_train::tools::commands;
use rand_core::{Rng, SeedableRng};
use std::path::Path;

/// The most a reader may allocate at once for an input of `len` bytes: `per_byte · len + fixed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bound {
    /// Bytes per input byte.
    pub per_byte: usize,
    /// Bytes whatever the input.
    pub fixed: usize,
}

impl Bound {
    /// The bound for an input of `len` bytes.
    pub fn at(&self, len: usize) -> usize {
        self.per_byte.saturating_mul(len).saturating_add(self.fixed)
    }
}

impl std::fmt::Display for Bound {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fixed = if self.fixed >= 1 << 20 && self.fixed.is_multiple_of(1 << 20) {
            format!("{} MiB", self.fixed >> 20)
        } else if self.fixed >= 1 << 10 && self.fixed.is_multiple_of(1 << 10) {
            format!("{} KiB", self.fixed >> 10)
        } else {
            format!("{} B", self.fixed)
        };
        match (self.per_byte, self.fixed) {
            (0, 0) => f.write_str("0 B"),
            (0, _) => f.write_str(&fixed),
            (k, 0) => write!(f, "{k} × len"),
            (k, _) => write!(f, "{k} × len + {fixed}"),
        }
    }
}

/// The bound of a reader that parses JSON into a `serde_json::Value`: a one-key object of
/// 5 bytes (`{"k":`) is a B-tree node of some 600 bytes, and the reader may clone part of the
/// tree (tree.json's `training`, a start state).
pub const JSON_BOUND: Bound = Bound {
    per_byte: 256,
    fixed: 64 << 10,
};

/// A reader under fuzzing.
pub trait Reader: Send + Sync {
    /// Its short name (`--target`).
    fn name(&self) -> &'static str;
    /// The function it calls.
    fn about(&self) -> &'static str;
    /// The allocation bound.
    fn bound(&self) -> Bound;
    /// One input into `out`; the value says which seed it came from (`usize::MAX`: none).
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize;
    /// Reads one input; `true` when the reader accepted it. Breaking an invariant panics.
    fn read(&self, bytes: &[u8], seed: usize) -> bool;
}

/// Every reader, in the order of the report.
pub fn all() -> Vec<Box<dyn Reader>> {
    let trainers = Trainers::new();
    vec![
        Box::new(TreeJson::new(&trainers)),
        Box::new(Blob::new(&trainers)),
        Box::new(WireFrames::new()),
        Box::new(CheckpointFile::new(&trainers)),
        Box::new(RpoCheckpointFile::new()),
        Box::new(ConfigJson::new(&trainers)),
        Box::new(StartStates::new()),
        Box::new(BridgeReplies::new()),
    ]
}

/// Short runs of real trainers: the checkpoints, configs and trees they write are the seeds.
struct Trainers(Vec<Trainer>);

impl Trainers {
    fn new() -> Self {
        let tiny = |env: &str, algo: Algo, linear: bool| {
            let mut c = registry::config_for(env, Preset::Default, algo);
            (c.simulation_steps, c.num_envs, c.max_leaf_nodes) = (200, 2, 4);
            (c.eval_interval, c.eval_episodes, c.evaluation_rollouts) = (1, 2, 2);
            c.use_linear_value_function = linear;
            c
        };
        let configs = [
            tiny("Pendulum-v1", Algo::DtpoC, false),
            tiny("CartPole-v1", Algo::Dtpo, false),
            tiny("MountainCarContinuous-v0", Algo::DtpoC, true),
            tiny("Acrobot-v1", Algo::Dtpo, true),
        ];
        Trainers(
            configs
                .into_iter()
                .enumerate()
                .map(|(i, c)| {
                    let mut t = Trainer::new(c).expect("a valid config");
                    // the first with no iteration run (no best tree yet), the others one in
                    if i > 0 {
                        t.step();
                    }
                    t
                })
                .collect(),
        )
    }

    fn trees(&self) -> Vec<TreeDocument> {
        self.0
            .iter()
            .map(|t| {
                let (policy, samples) = t.best_policy();
                artifacts::document(t.plant(), &policy, t.encoding(), &samples, serde_json::Map::new())
            })
            .collect()
    }
}

/// The tree.json files checked into the repository (the test fixture, the firmware's, the arm's).
const TREE_FILES: [&[u8]; 3] = [
    include_bytes!("../../tests/fixtures/trees/reference-dtpoc-seed1.tree.json"),
    include_bytes!("../../firmware-example/tree.json"),
    include_bytes!("../../examples/planar-arm/tree.json"),
];

/// `dtpo_core::format::read_tree_json`, lax and strict.
struct TreeJson {
    seeds: Vec<Vec<u8>>,
}

impl TreeJson {
    fn new(trainers: &Trainers) -> Self {
        let mut seeds: Vec<Vec<u8>> = TREE_FILES.iter().map(|f| f.to_vec()).collect();
        seeds.extend(trainers.trees().iter().map(|d| d.to_json().into_bytes()));
        TreeJson { seeds }
    }
}

impl Reader for TreeJson {
    fn name(&self) -> &'static str {
        "tree-json"
    }
    fn about(&self) -> &'static str {
        "dtpo_core::format::read_tree_json (lax and strict)"
    }
    fn bound(&self) -> Bound {
        JSON_BOUND
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Json, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], _: usize) -> bool {
        let Ok(doc) = read_tree_json(bytes, ReadOptions { strict: false }) else {
            return false;
        };
        let strict = read_tree_json(bytes, ReadOptions { strict: true });
        if let Ok(s) = &strict {
            assert_eq!(s, &doc, "strict and lax read the same file differently");
        }
        // What was accepted is written back and read back as the same tree.
        let again = read_tree_json(doc.to_json().as_bytes(), ReadOptions { strict: false })
            .unwrap_or_else(|e| panic!("an accepted tree.json does not read back once written: {e}"));
        assert_eq!(again.tree, doc.tree, "the tree changed on the round trip");
        true
    }
}

/// `dtpo_core::blob::decode` (heapless) and `decode_to_owned`.
struct Blob {
    seeds: Vec<Vec<u8>>,
}

impl Blob {
    fn new(trainers: &Trainers) -> Self {
        let mut docs: Vec<TreeDocument> = TREE_FILES
            .iter()
            .map(|f| read_tree_json(f, ReadOptions::default()).expect("the checked-in trees read"))
            .collect();
        docs.extend(trainers.trees());
        let seeds = docs
            .iter()
            .map(|d| {
                let enc = match d.obs_encoding {
                    ObsEncoding::F32 => None,
                    ObsEncoding::Fixed(f) => Some(f),
                };
                blob::encode_to_vec(&d.tree, enc).expect("a tree encodes")
            })
            .collect();
        Blob { seeds }
    }
}

impl Reader for Blob {
    fn name(&self) -> &'static str {
        "blob"
    }
    fn about(&self) -> &'static str {
        "dtpo_core::blob::decode::<64, 512> and decode_to_owned"
    }
    fn bound(&self) -> Bound {
        Bound {
            per_byte: 16,
            fixed: 2 << 20,
        }
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Binary, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], _: usize) -> bool {
        let fixed = blob::decode::<64, 512>(bytes);
        let owned = blob::decode_to_owned(bytes);
        if let Ok((tree, enc)) = &fixed {
            let (o, oenc) = owned
                .as_ref()
                .expect("heapless accepted what the owned decoder refused");
            assert!(o.nodes() == tree.nodes() && o.params() == tree.params() && oenc == enc);
        }
        if let Ok((tree, enc)) = &owned {
            let back = blob::encode_to_vec(tree, *enc).expect("a decoded tree encodes");
            let (again, _) = blob::decode_to_owned(&back).expect("a re-encoded blob decodes");
            assert_eq!(again.nodes(), tree.nodes());
        }
        owned.is_ok()
    }
}

/// A stream of frames: valid sensor frames of 2 (Pendulum's) and other sizes, actuator frames,
/// delimiters.
fn frame_stream(rng: &mut FuzzRng) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; 128];
    let mut scratch = [0u8; 128];
    for seq in 0..(1 + rng.next_u32() % 6) {
        let v = |rng: &mut FuzzRng| f64::from(rng.next_u32() as i32) / 1e8;
        let measured: Vec<f64> = (0..(rng.next_u32() % 5)).map(|_| v(rng)).collect();
        let sensors = Sensors {
            seq,
            measured: &measured,
        };
        let commands = [v(rng) as f32, v(rng) as f32];
        let answer = Commands {
            seq,
            commands: &commands[..1 + (rng.next_u32() % 2) as usize],
            status: Status::Ok,
            errors: rng.next_u32() % 3,
        };
        let frame = match rng.next_u32() % 4 {
            0 => wire::encode_with(&answer, &mut scratch, &mut buf),
            1 => wire::encode_with(&sensors, &mut scratch, &mut buf),
            _ => wire::encode(
                &SensorFrame {
                    seq,
                    measured: [v(rng), v(rng)],
                },
                &mut buf,
            ),
        };
        out.extend_from_slice(frame.expect("a frame fits 128 bytes"));
    }
    out
}

/// The device side: firmware-example's Pendulum controller and dtpo-firmware's controller of other sizes,
/// fed the stream; and the host side: `FrameReader` and `decode_commands` on the same bytes.
struct WireFrames {
    seeds: Vec<Vec<u8>>,
}

impl WireFrames {
    fn new() -> Self {
        let mut rng = FuzzRng::seed_from_u64(22);
        WireFrames {
            seeds: (0..32).map(|_| frame_stream(&mut rng)).collect(),
        }
    }
}

/// One actuator frame the controller sent must decode (as the host reads it) with `M` commands.
fn check_answer<const M: usize>(frame: &[u8]) -> Status {
    let mut copy = [0u8; MAX_FRAME];
    let copy = copy
        .get_mut(..frame.len())
        .expect("an answer longer than the frame buffer");
    copy.copy_from_slice(frame);
    let mut commands = [f32::NAN; M];
    let answer = wire::decode_commands(copy, &mut commands).expect("the controller sent a frame that does not decode");
    assert!(
        answer.status == Status::Ok || commands.iter().all(|c| *c == 0.0),
        "a refused frame got a non-zero command"
    );
    answer.status
}

impl Reader for WireFrames {
    fn name(&self) -> &'static str {
        "wire"
    }
    fn about(&self) -> &'static str {
        "firmware Controller::feed (2→1 and 4→3), FrameReader + wire::decode, decode_commands"
    }
    fn bound(&self) -> Bound {
        Bound { per_byte: 0, fixed: 0 }
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        if rng.next_u32().is_multiple_of(4) {
            // a long stream: many frames one after another, some mutated
            out.clear();
            for _ in 0..(1 + rng.next_u32() % 16) {
                let mut f = frame_stream(rng);
                if rng.next_u32() & 1 == 0 {
                    mutate::mutate(rng, Kind::Binary, &self.seeds, &mut f);
                }
                out.extend(f);
            }
            return usize::MAX;
        }
        mutate::input(rng, Kind::Binary, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], _: usize) -> bool {
        let delimiters = bytes.iter().filter(|b| **b == 0).count();
        let mut ok = 0usize;
        let mut answers = 0usize;
        let mut pendulum = firmware::pendulum_controller();
        pendulum.feed(bytes, &mut |frame| {
            answers += 1;
            ok += usize::from(check_answer::<1>(frame) == Status::Ok);
        });
        assert_eq!(
            answers, delimiters,
            "the controller must answer every chunk exactly once"
        );
        let observe = |m: &[f64; 4]| [(m[0] + m[1]) as f32, (m[2] - m[3]) as f32];
        let act = |o: &[f32; 2]| [o[0], o[1], o[0] * o[1]];
        let mut other: dtpo_firmware::Controller<_, _, 4, 2, 3, { wire::frame_len(4, 3) }> =
            dtpo_firmware::Controller::new(observe, act);
        let mut other_answers = 0usize;
        other.feed(bytes, &mut |frame| {
            other_answers += 1;
            let _ = check_answer::<3>(frame);
        });
        assert_eq!(other_answers, delimiters);
        // The host side reads the same bytes as the firmware's answers.
        let mut reader = FrameReader::<MAX_FRAME>::new();
        for b in bytes {
            if let Some(Chunk::Frame(chunk)) = reader.push(*b) {
                let mut copy = [0u8; MAX_FRAME];
                let copy = &mut copy[..chunk.len()];
                copy.copy_from_slice(chunk);
                let mut commands = [0f32; 1];
                let _ = wire::decode_commands(copy, &mut commands);
                let _ = wire::decode::<ActuatorFrame<1>, MAX_FRAME>(chunk);
            }
        }
        ok > 0
    }
}

/// `checkpoint_file::decode::<Checkpoint>` then `Trainer::from_checkpoint`, the resume path.
struct CheckpointFile {
    seeds: Vec<Vec<u8>>,
}

impl CheckpointFile {
    fn new(trainers: &Trainers) -> Self {
        CheckpointFile {
            seeds: trainers
                .0
                .iter()
                .map(|t| {
                    // the wall time zeroed: the seeds, and so the run's inputs, are the same every time
                    let mut cp = t.checkpoint();
                    cp.wall_seconds = 0.0;
                    checkpoint_file::encode(&cp).expect("a checkpoint encodes")
                })
                .collect(),
        }
    }
}

impl Reader for CheckpointFile {
    fn name(&self) -> &'static str {
        "checkpoint"
    }
    fn about(&self) -> &'static str {
        "checkpoint_file::decode::<Checkpoint> + Trainer::from_checkpoint"
    }
    fn bound(&self) -> Bound {
        Bound {
            per_byte: 16,
            fixed: 16 << 20,
        }
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Binary, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], _: usize) -> bool {
        let Ok(cp) = checkpoint_file::decode::<Checkpoint>(bytes, Path::new("run/checkpoint.bin")) else {
            return false;
        };
        // A bridged plant would start Python here; its own reader is `bridge`.
        if gym::gym_id(&cp.config.env_id).is_some() {
            return false;
        }
        Trainer::from_checkpoint(cp).is_ok()
    }
}

/// `baseline_run::decode_checkpoint` then `BaselineTrainer::from_checkpoint`, the resume path of
/// `train --algo rpo|ppo`.
struct RpoCheckpointFile {
    seeds: Vec<Vec<u8>>,
}

impl RpoCheckpointFile {
    fn new() -> Self {
        let small = |base: BaselineConfig, steps: bool| {
            let config = BaselineConfig {
                total_timesteps: 4 * 64,
                num_steps: 64,
                num_minibatches: 2,
                update_epochs: 1,
                seed: 7,
                ..base
            };
            let mut t = BaselineTrainer::new(config).expect("a valid RPO config");
            if steps {
                t.step();
            }
            let mut cp = t.checkpoint();
            cp.wall_seconds = 0.0;
            checkpoint_file::encode(&cp).expect("a checkpoint encodes")
        };
        RpoCheckpointFile {
            seeds: vec![
                small(BaselineConfig::rpo(), false),
                small(BaselineConfig::ppo_discrete(), true),
                small(
                    BaselineConfig {
                        normalize: Normalize::Shared,
                        num_envs: 2,
                        ..BaselineConfig::ppo_discrete()
                    },
                    true,
                ),
            ],
        }
    }
}

impl Reader for RpoCheckpointFile {
    fn name(&self) -> &'static str {
        "rpo-checkpoint"
    }
    fn about(&self) -> &'static str {
        "baseline_run::decode_checkpoint + BaselineTrainer::from_checkpoint"
    }
    fn bound(&self) -> Bound {
        Bound {
            per_byte: 16,
            fixed: 16 << 20,
        }
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Binary, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], _: usize) -> bool {
        let Ok(cp) = dtpo_train::store::baseline_run::decode_checkpoint(bytes, Path::new("run/checkpoint.bin")) else {
            return false;
        };
        if gym::gym_id(&cp.config.env_id).is_some() {
            return false;
        }
        BaselineTrainer::from_checkpoint(cp).is_ok()
    }
}

/// `run::check_config_text`: config.json beside a checkpoint, on resume.
struct ConfigJson {
    seeds: Vec<Vec<u8>>,
    configs: Vec<TrainConfig>,
}

impl ConfigJson {
    fn new(trainers: &Trainers) -> Self {
        let configs: Vec<TrainConfig> = trainers.0.iter().map(|t| t.config().clone()).collect();
        let seeds = configs
            .iter()
            .map(|c| (serde_json::to_string_pretty(c).expect("a config is JSON") + "\n").into_bytes())
            .collect();
        ConfigJson { seeds, configs }
    }
}

impl Reader for ConfigJson {
    fn name(&self) -> &'static str {
        "config-json"
    }
    fn about(&self) -> &'static str {
        "store::run::check_config_text (config.json against the checkpoint's config)"
    }
    fn bound(&self) -> Bound {
        JSON_BOUND
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Json, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], seed: usize) -> bool {
        // `read_to_string` refuses what is not UTF-8, as here.
        let Ok(text) = std::str::from_utf8(bytes) else {
            return false;
        };
        let config = &self.configs[if seed < self.configs.len() { seed } else { 0 }];
        run::check_config_text(Path::new("run"), text, config).is_ok()
    }
}

/// `tools::commands::parse_initial_states` (`dtpo-train eval --initial-states FILE`) on every
/// registered plant.
struct StartStates {
    seeds: Vec<Vec<u8>>,
    /// The registered plant of each seed.
    plants: Vec<&'static str>,
}

fn states_json<E: Env<OBS, ACT> + Default, const OBS: usize, const ACT: usize>(rng: &mut FuzzRng, n: usize) -> Vec<u8> {
    let states: Vec<E::State> = (0..n)
        .map(|_| {
            let mut env = E::default();
            env.reset(rng);
            env.state()
        })
        .collect();
    serde_json::to_vec_pretty(&states).expect("a state is JSON")
}

impl StartStates {
    fn new() -> Self {
        let mut rng = FuzzRng::seed_from_u64(22);
        let mut seeds = Vec::new();
        let mut plants = Vec::new();
        for n in [1, 3] {
            for (id, json) in [
                (Pendulum::ID, states_json::<Pendulum, 3, 1>(&mut rng, n)),
                (CartPole::ID, states_json::<CartPole, 4, 1>(&mut rng, n)),
                (Acrobot::ID, states_json::<Acrobot, 6, 1>(&mut rng, n)),
                (MountainCar::ID, states_json::<MountainCar, 2, 1>(&mut rng, n)),
                (
                    MountainCarContinuous::ID,
                    states_json::<MountainCarContinuous, 2, 1>(&mut rng, n),
                ),
            ] {
                seeds.push(json);
                plants.push(id);
            }
        }
        // Pendulum's documented pair form and its named form.
        seeds.push(b"[[0.5, -1.0], [3.0, 0.0], {\"theta\": 1.0, \"theta_dot\": 0.25}]".to_vec());
        plants.push(Pendulum::ID);
        StartStates { seeds, plants }
    }
}

impl Reader for StartStates {
    fn name(&self) -> &'static str {
        "start-states"
    }
    fn about(&self) -> &'static str {
        "tools::commands::parse_initial_states (eval --initial-states) on the 5 native plants"
    }
    fn bound(&self) -> Bound {
        JSON_BOUND
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        mutate::input(rng, Kind::Json, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], seed: usize) -> bool {
        let Ok(text) = std::str::from_utf8(bytes) else {
            return false;
        };
        let id = self.plants.get(seed).copied().unwrap_or(Pendulum::ID);
        let plant = registry::make(id).expect("a registered plant");
        commands::parse_initial_states(text, Path::new("starts.json"), plant.as_ref()).is_ok()
    }
}

/// `sim::gym::read_replies`: the SPEC reply, then RESET and STEP replies for two lanes.
struct BridgeReplies {
    /// SPEC payloads (JSON), with their gymnasium id and observation size.
    specs: Vec<(&'static str, Vec<u8>, usize)>,
    json_seeds: Vec<Vec<u8>>,
    seeds: Vec<Vec<u8>>,
}

const LANES: usize = 2;

fn reply_frame(status: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = ((payload.len() + 1) as u32).to_le_bytes().to_vec();
    f.push(status);
    f.extend_from_slice(payload);
    f
}

impl BridgeReplies {
    fn new() -> Self {
        let specs: Vec<(&'static str, Vec<u8>, usize)> = vec![
            (
                "CartPole-v1",
                br#"{"obs_low": [-4.8, null, -0.41887903, null], "obs_high": [4.8, null, 0.41887903, null], "action": {"discrete": 2}, "max_episode_steps": 500, "reward_threshold": 475.0, "gymnasium": "1.4.0", "python": "3.12.3"}"#.to_vec(),
                4,
            ),
            (
                "Pendulum-v1",
                br#"{"obs_low": [-1.0, -1.0, -8.0], "obs_high": [1.0, 1.0, 8.0], "action": {"low": [-2.0], "high": [2.0]}, "max_episode_steps": 200, "reward_threshold": null, "gymnasium": "1.4.0", "python": "3.12.3"}"#.to_vec(),
                3,
            ),
            (
                "LunarLander-v3",
                br#"{"obs_low": [-2.5, -2.5, -10.0, -10.0, -6.2831855, -10.0, 0.0, 0.0], "obs_high": [2.5, 2.5, 10.0, 10.0, 6.2831855, 10.0, 1.0, 1.0], "action": {"low": [-1.0, -1.0], "high": [1.0, 1.0]}, "max_episode_steps": 1000, "reward_threshold": 200, "gymnasium": "1.4.0", "python": "3.12.3"}"#.to_vec(),
                8,
            ),
        ];
        let seeds = specs.iter().map(|(_, json, obs)| Self::stream(json, *obs)).collect();
        let json_seeds = specs.iter().map(|(_, json, _)| json.clone()).collect();
        BridgeReplies {
            specs,
            json_seeds,
            seeds,
        }
    }

    /// A SPEC reply, a RESET reply and a STEP reply for `LANES` lanes of `obs` observations.
    fn stream(spec: &[u8], obs: usize) -> Vec<u8> {
        let mut s = reply_frame(0, spec);
        let obs_rows: Vec<u8> = (0..LANES * obs).flat_map(|i| (i as f32 * 0.25).to_le_bytes()).collect();
        s.extend(reply_frame(0, &obs_rows));
        let mut step = obs_rows.clone();
        step.extend((0..LANES).flat_map(|i| (i as f64 - 1.0).to_le_bytes()));
        step.extend((0..LANES as u8).map(|i| i & 3));
        s.extend(reply_frame(0, &step));
        s
    }
}

impl Reader for BridgeReplies {
    fn name(&self) -> &'static str {
        "bridge"
    }
    fn about(&self) -> &'static str {
        "sim::gym::read_replies (SPEC JSON, RESET and STEP frames of the bridge)"
    }
    fn bound(&self) -> Bound {
        JSON_BOUND
    }
    fn generate(&self, rng: &mut FuzzRng, out: &mut Vec<u8>) -> usize {
        if rng.next_u32() & 1 == 0 {
            // structure-aware: a mutated SPEC JSON, framed with its true length, then valid frames
            let which = (rng.next_u64() % self.specs.len() as u64) as usize;
            let mut json = self.specs[which].1.clone();
            for _ in 0..(1 + rng.next_u32() % 4) {
                mutate::mutate(rng, Kind::Json, &self.json_seeds, &mut json);
            }
            out.clear();
            out.extend(Self::stream(&json, self.specs[which].2));
            if rng.next_u32().is_multiple_of(8) {
                out.extend(reply_frame(1, b"gymnasium.error.Error: lane 7 is not there"));
            }
            return which;
        }
        mutate::input(rng, Kind::Binary, &self.seeds, out)
    }
    fn read(&self, bytes: &[u8], seed: usize) -> bool {
        let id = self.specs.get(seed).map_or("Unknown-v0", |s| s.0);
        gym::read_replies(id, bytes, LANES).is_ok()
    }
}
