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
use dtpo_core::env::{CartPole, CartPoleState, Env};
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

/// From every recorded state (with its step count) and action, one step lands on the recorded
/// step; the reset observation of every initial state is the recorded one. Returns the worst
/// state error.
fn check_one_step<E, const OBS: usize>(file: &str, make: impl Fn() -> E, codec: &StateCodec<E::State>) -> f64
where
    E: Env<OBS, 1>,
{
    let episodes = load(file, codec);
    let (mut worst, mut steps) = (0.0f64, 0);
    for ep in &episodes {
        let mut env = make();
        assert_eq!(
            env.reset_to(ep.initial_state),
            ep.initial_obs.as_slice(),
            "{file} ep {} reset",
            ep.index
        );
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
    eprintln!("{file}: one step from {steps} recorded states, worst state error {worst:e}");
    worst
}

/// How a replay went: the first step whose state is off by more than the tolerance (`None`: none
/// is) and the worst state error before it.
#[derive(Debug)]
struct Replay {
    index: u64,
    parted_at: Option<usize>,
    worst: f64,
}

/// Each episode replayed open loop from its reset state, checking that every step before it parts
/// from the recording (by more than `tolerance`) has the recorded reward and flags.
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
            worst: 0.0,
        };
        for t in 0..ep.actions.len() {
            let step = env.step(&[ep.actions[t]]);
            let ds = state_err(codec, &env.state(), &ep.state[t]);
            if ds > tolerance {
                r.parted_at = Some(t);
                break;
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
    check_one_step("cartpole.json", CartPole::default, &CARTPOLE);
}

#[test]
fn cartpole_replays_within_1e_10() {
    let replays = replay("cartpole.json", CartPole::default, &CARTPOLE, 1e-10);
    assert_replays_within(&replays, "cartpole.json", 1e-10);
}
