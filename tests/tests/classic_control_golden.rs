//! dtpo-core's CartPole-v1, Acrobot-v1, MountainCar-v0 and MountainCarContinuous-v0 against
//! trajectories recorded from gymnasium's own environments (`tests/fixtures/gymnasium`, see its
//! README).
//!
//! Two checks per file: one step from every recorded state (restored with its step count) lands on
//! the recorded next state within 1e-14, with the recorded observation (as `f32`), reward,
//! `terminated` and `truncated` exactly; and whole episodes replayed open loop from the reset state
//! stay within 1e-10 of the recording, as far as the dynamics allow (Acrobot is chaotic: a last-bit
//! difference between `libm` and glibc grows until the replay parts, at a measured step).

use crate::util::{fixture_path, read_json};
use dtpo_core::env::{
    Acrobot, AcrobotParams, AcrobotState, CartPole, CartPoleParams, CartPoleState, Env, MountainCar,
    MountainCarContinuous, MountainCarContinuousParams, MountainCarParams, MountainCarState, Numerics,
};
use serde_json::Value;

/// How a plant's state is written in the files (`[x, ẋ, θ, θ̇]` etc.).
struct StateCodec<S> {
    read: fn(&[f64]) -> S,
    values: fn(&S) -> Vec<f64>,
}

struct Episode<S> {
    index: u64,
    initial_state: S,
    initial_obs: Vec<f32>,
    actions: Vec<f32>,
    obs: Vec<Vec<f32>>,
    reward: Vec<f64>,
    state: Vec<S>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn f32s(v: &Value) -> Vec<f32> {
    f64s(v).into_iter().map(|x| x as f32).collect()
}

fn bools(v: &Value) -> Vec<bool> {
    v.as_array().unwrap().iter().map(|b| b.as_bool().unwrap()).collect()
}

fn load<S>(file: &str, codec: &StateCodec<S>) -> Vec<Episode<S>> {
    let doc = read_json(&fixture_path("gymnasium").join(file));
    let state = |v: &Value| (codec.read)(&f64s(v));
    doc["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| Episode {
            index: e["index"].as_u64().unwrap(),
            initial_state: state(&e["initial_state"]),
            initial_obs: f32s(&e["initial_obs"]),
            actions: f32s(&e["actions"]),
            obs: e["obs"].as_array().unwrap().iter().map(f32s).collect(),
            reward: f64s(&e["reward"]),
            state: e["state"].as_array().unwrap().iter().map(state).collect(),
            terminated: bools(&e["terminated"]),
            truncated: bools(&e["truncated"]),
        })
        .collect()
}

fn state_err<S>(codec: &StateCodec<S>, a: &S, b: &S) -> f64 {
    let (a, b) = ((codec.values)(a), (codec.values)(b));
    a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The file's `env_spec` is the plant's id, time limit and solve threshold, and each of
/// `constants` (gymnasium's attribute name, the plant's default) is the recorded one.
fn check_spec<E: Env<OBS, 1>, const OBS: usize>(file: &str, env: &E, constants: &[(&str, f64)]) {
    let doc = read_json(&fixture_path("gymnasium").join(file));
    let spec = &doc["env_spec"];
    assert_eq!(spec["id"], E::ID, "{file}");
    assert_eq!(spec["max_episode_steps"], env.max_episode_steps(), "{file}");
    assert_eq!(spec["reward_threshold"].as_f64(), E::REWARD_THRESHOLD, "{file}");
    for (name, value) in constants {
        assert_eq!(doc["constants"][name].as_f64(), Some(*value), "{file}: {name}");
    }
}

/// How many `f32` steps apart `a` and `b` are (both finite, of one sign).
fn ulps_apart(a: f32, b: f32) -> u32 {
    assert_eq!(a.is_sign_negative(), b.is_sign_negative(), "{a} {b}");
    a.to_bits().abs_diff(b.to_bits())
}

/// From every recorded state (with its step count) and action, one step lands on the recorded
/// step; the reset observation of every initial state is the recorded one, to within
/// `reset_obs_ulps` `f32` steps. Returns the worst state error.
fn check_one_step<E, const OBS: usize>(
    file: &str,
    make: impl Fn() -> E,
    codec: &StateCodec<E::State>,
    reset_obs_ulps: u32,
) -> f64
where
    E: Env<OBS, 1>,
{
    let episodes = load(file, codec);
    let (mut worst, mut steps, mut reset_off) = (0.0f64, 0, 0);
    for ep in &episodes {
        let mut env = make();
        let obs = env.reset_to(ep.initial_state);
        for (d, (&mine, &theirs)) in obs.iter().zip(&ep.initial_obs).enumerate() {
            let ulps = ulps_apart(mine, theirs);
            assert!(
                ulps <= reset_obs_ulps,
                "{file} ep {} reset obs[{d}]: {mine} vs {theirs}",
                ep.index
            );
            reset_off += usize::from(ulps > 0);
        }
        for t in 0..ep.actions.len() {
            let before = if t == 0 { ep.initial_state } else { ep.state[t - 1] };
            env.restore(before, t as u32);
            let step = env.step(&[ep.actions[t]]);
            let at = format!("{file} ep {} step {t}", ep.index);
            let ds = state_err(codec, &env.state(), &ep.state[t]);
            assert!(ds <= 1e-14, "{at}: state off by {ds:e}");
            assert_eq!(step.obs, ep.obs[t].as_slice(), "{at}: observation");
            assert_eq!(step.reward, ep.reward[t], "{at}: reward");
            assert_eq!(
                (step.terminated, step.truncated),
                (ep.terminated[t], ep.truncated[t]),
                "{at}: terminated, truncated"
            );
            worst = worst.max(ds);
            steps += 1;
        }
    }
    eprintln!(
        "{file}: one step from {steps} recorded states, worst state error {worst:e}; \
         {reset_off} reset observation values one f32 ulp off"
    );
    worst
}

/// How a replay went: the first step whose state is off by more than the tolerance and by more
/// than 1e-3 (`None`: none is), the worst state error before the first, and over the episode.
#[derive(Debug)]
struct Replay {
    index: u64,
    parted_at: Option<usize>,
    lost_at: Option<usize>,
    worst: f64,
    worst_overall: f64,
}

/// Each episode replayed open loop from its reset state, checking that every step before it parts
/// from the recording (by more than `tolerance`) has the recorded reward and flags; after that, the
/// replay goes on with the recorded actions only to measure.
fn replay<E, const OBS: usize>(
    file: &str,
    make: impl Fn() -> E,
    codec: &StateCodec<E::State>,
    tolerance: f64,
) -> Vec<Replay>
where
    E: Env<OBS, 1>,
{
    let mut replays = Vec::new();
    for ep in load(file, codec) {
        let mut env = make();
        env.reset_to(ep.initial_state);
        let mut r = Replay {
            index: ep.index,
            parted_at: None,
            lost_at: None,
            worst: 0.0,
            worst_overall: 0.0,
        };
        for t in 0..ep.actions.len() {
            let step = env.step(&[ep.actions[t]]);
            let ds = state_err(codec, &env.state(), &ep.state[t]);
            r.worst_overall = r.worst_overall.max(ds);
            if ds > 1e-3 && r.lost_at.is_none() {
                r.lost_at = Some(t);
            }
            if ds > tolerance && r.parted_at.is_none() {
                r.parted_at = Some(t);
            }
            if r.parted_at.is_some() {
                continue;
            }
            r.worst = r.worst.max(ds);
            let at = format!("{file} ep {} step {t}", ep.index);
            assert_eq!(step.reward, ep.reward[t], "{at}: reward");
            assert_eq!(
                (step.terminated, step.truncated),
                (ep.terminated[t], ep.truncated[t]),
                "{at}: terminated, truncated"
            );
        }
        replays.push(r);
    }
    replays
}

/// Replays must not part at all.
fn assert_replays_within(replays: &[Replay], file: &str, tolerance: f64) {
    for r in replays {
        assert_eq!(
            r.parted_at, None,
            "{file} ep {}: replay off by more than {tolerance:e}",
            r.index
        );
    }
    let worst = replays.iter().map(|r| r.worst).fold(0.0, f64::max);
    eprintln!("{file}: every replay within {tolerance:e}, worst state error {worst:e}");
}

const CARTPOLE: StateCodec<CartPoleState> = StateCodec {
    read: |v| CartPoleState {
        x: v[0],
        x_dot: v[1],
        theta: v[2],
        theta_dot: v[3],
    },
    values: |s| vec![s.x, s.x_dot, s.theta, s.theta_dot],
};

#[test]
fn cartpole_one_step_parity() {
    check_one_step("cartpole.json", CartPole::default, &CARTPOLE, 0);
}

#[test]
fn cartpole_replays_within_1e_10() {
    let replays = replay("cartpole.json", CartPole::default, &CARTPOLE, 1e-10);
    assert_replays_within(&replays, "cartpole.json", 1e-10);
}

const ACROBOT: StateCodec<AcrobotState> = StateCodec {
    read: |v| AcrobotState {
        theta1: v[0],
        theta2: v[1],
        theta1_dot: v[2],
        theta2_dot: v[3],
    },
    values: |s| vec![s.theta1, s.theta2, s.theta1_dot, s.theta2_dot],
};

/// gymnasium computes the reset observation's cos/sin of the `float32` reset state with NumPy's
/// `float32` routines, about one argument in a thousand one ulp away from the correctly rounded
/// value (see `dtpo_core::env::Acrobot`): one ulp is allowed there.
#[test]
fn acrobot_one_step_parity() {
    check_one_step("acrobot.json", Acrobot::default, &ACROBOT, 1);
}

/// The low-energy random episode and the two swing-ups replay within 1e-10 to their end; episode
/// 3, 500 steps with the second link spinning, parts at step 167 (measured: off by more than 1e-10
/// from there, by at most 2.3e-10 to its end), so the bound is asserted up to that step only.
#[test]
fn acrobot_replays_within_1e_10_until_the_measured_step() {
    const PARTS: [(u64, usize); 1] = [(3, 167)];
    let replays = replay("acrobot.json", Acrobot::default, &ACROBOT, 1e-10);
    for r in &replays {
        eprintln!("acrobot.json {r:?}");
        match PARTS.iter().find(|(i, _)| *i == r.index) {
            Some(&(_, at)) => assert!(
                r.parted_at.is_none_or(|t| t >= at),
                "ep {}: parted at {:?}, before the measured step {at}",
                r.index,
                r.parted_at
            ),
            None => assert_eq!(r.parted_at, None, "ep {}: replay off by more than 1e-10", r.index),
        }
    }
}

const MOUNTAIN_CAR: StateCodec<MountainCarState> = StateCodec {
    read: |v| MountainCarState {
        position: v[0],
        velocity: v[1],
    },
    values: |s| vec![s.position, s.velocity],
};

#[test]
fn mountain_car_one_step_parity() {
    check_one_step("mountain_car.json", MountainCar::default, &MOUNTAIN_CAR, 0);
}

#[test]
fn mountain_car_replays_within_1e_10() {
    let replays = replay("mountain_car.json", MountainCar::default, &MOUNTAIN_CAR, 1e-10);
    assert_replays_within(&replays, "mountain_car.json", 1e-10);
}

fn mountain_car_continuous(numerics: Numerics) -> impl Fn() -> MountainCarContinuous {
    move || {
        MountainCarContinuous::new(MountainCarContinuousParams {
            numerics,
            ..MountainCarContinuousParams::default()
        })
    }
}

#[test]
fn mountain_car_continuous_numpy2_one_step_parity() {
    let make = mountain_car_continuous(Numerics::NumPy2);
    check_one_step("mountain_car_continuous_numpy2.json", make, &MOUNTAIN_CAR, 0);
}

#[test]
fn mountain_car_continuous_numpy2_replays_within_1e_10() {
    let file = "mountain_car_continuous_numpy2.json";
    let replays = replay(file, mountain_car_continuous(Numerics::NumPy2), &MOUNTAIN_CAR, 1e-10);
    assert_replays_within(&replays, file, 1e-10);
}

#[test]
fn mountain_car_continuous_numpy1_one_step_parity_with_float64_numerics() {
    let make = mountain_car_continuous(Numerics::Float64);
    check_one_step("mountain_car_continuous_numpy1.json", make, &MOUNTAIN_CAR, 0);
}

#[test]
fn mountain_car_continuous_numpy1_replays_within_1e_10_with_float64_numerics() {
    let file = "mountain_car_continuous_numpy1.json";
    let replays = replay(file, mountain_car_continuous(Numerics::Float64), &MOUNTAIN_CAR, 1e-10);
    assert_replays_within(&replays, file, 1e-10);
}

/// Each numerics against the other's file: the two part (as the files record), so the right
/// `Numerics` is needed to reproduce either.
#[test]
fn mountain_car_continuous_numerics_are_not_interchangeable() {
    for (file, numerics) in [
        ("mountain_car_continuous_numpy1.json", Numerics::NumPy2),
        ("mountain_car_continuous_numpy2.json", Numerics::Float64),
    ] {
        let replays = replay(file, mountain_car_continuous(numerics), &MOUNTAIN_CAR, 1e-10);
        eprintln!("{file} with {numerics:?}: {replays:?}");
        assert!(
            replays.iter().all(|r| r.parted_at.is_some()),
            "{file} with {numerics:?}"
        );
    }
}

#[test]
fn recorded_specs_and_constants_are_the_defaults() {
    let c = CartPoleParams::default();
    check_spec(
        "cartpole.json",
        &CartPole::default(),
        &[
            ("gravity", c.gravity),
            ("masscart", c.mass_cart),
            ("masspole", c.mass_pole),
            ("length", c.half_length),
            ("force_mag", c.force_mag),
            ("tau", c.tau),
            ("theta_threshold_radians", c.theta_threshold),
            ("x_threshold", c.x_threshold),
        ],
    );
    let a = AcrobotParams::default();
    check_spec(
        "acrobot.json",
        &Acrobot::default(),
        &[
            ("dt", a.dt),
            ("LINK_LENGTH_1", a.link_length_1),
            ("LINK_MASS_1", a.link_mass_1),
            ("LINK_MASS_2", a.link_mass_2),
            ("LINK_COM_POS_1", a.link_com_pos_1),
            ("LINK_COM_POS_2", a.link_com_pos_2),
            ("LINK_MOI", a.link_moi),
            ("MAX_VEL_1", a.max_vel_1),
            ("MAX_VEL_2", a.max_vel_2),
        ],
    );
    let m = MountainCarParams::default();
    check_spec(
        "mountain_car.json",
        &MountainCar::default(),
        &[
            ("min_position", m.min_position),
            ("max_position", m.max_position),
            ("max_speed", m.max_speed),
            ("goal_position", m.goal_position),
            ("goal_velocity", m.goal_velocity),
            ("force", m.force),
            ("gravity", m.gravity),
        ],
    );
    let k = MountainCarContinuousParams::default();
    for file in [
        "mountain_car_continuous_numpy2.json",
        "mountain_car_continuous_numpy1.json",
    ] {
        check_spec(
            file,
            &MountainCarContinuous::default(),
            &[
                ("min_action", f64::from(k.min_action)),
                ("max_action", f64::from(k.max_action)),
                ("min_position", k.min_position),
                ("max_position", k.max_position),
                ("max_speed", k.max_speed),
                ("goal_position", k.goal_position),
                ("goal_velocity", k.goal_velocity),
                ("power", k.power),
                ("gravity", k.gravity),
            ],
        );
    }
}
