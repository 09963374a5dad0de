//! dtpo-core's Pendulum against trajectories recorded from gymnasium's own `Pendulum-v1`
//! (`tests/fixtures/gymnasium`, see its README).

use crate::util::{fixture_path, read_json};
use dtpo_core::env::{Env, Numerics, Pendulum, PendulumParams, PendulumState};
use serde_json::Value;

struct Episode {
    index: usize,
    /// The closed-loop swing-up and balance episodes: the balancing amplifies last-bit differences.
    balancing: bool,
    initial_state: PendulumState,
    initial_obs: [f32; 3],
    actions: Vec<f32>,
    obs: Vec<[f32; 3]>,
    reward: Vec<f64>,
    state: Vec<PendulumState>,
    truncated: Vec<bool>,
    first_divergence: usize,
    /// Largest reward difference to the other numerics, as recorded.
    reward_divergence: f64,
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn state(v: &Value) -> PendulumState {
    let s = f64s(v);
    PendulumState {
        theta: s[0],
        theta_dot: s[1],
    }
}

fn obs(v: &Value) -> [f32; 3] {
    let o = f64s(v);
    [o[0] as f32, o[1] as f32, o[2] as f32]
}

fn load(file: &str) -> Vec<Episode> {
    let doc = read_json(&fixture_path("gymnasium").join(file));
    doc["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| Episode {
            index: e["index"].as_u64().unwrap() as usize,
            balancing: e["kind"] == "energy_pump",
            initial_state: state(&e["initial_state"]),
            initial_obs: obs(&e["initial_obs"]),
            actions: f64s(&e["actions"]).into_iter().map(|a| a as f32).collect(),
            obs: e["obs"].as_array().unwrap().iter().map(obs).collect(),
            reward: f64s(&e["reward"]),
            state: e["state"].as_array().unwrap().iter().map(state).collect(),
            truncated: e["truncated"]
                .as_array()
                .unwrap()
                .iter()
                .map(|b| b.as_bool().unwrap())
                .collect(),
            first_divergence: e["divergence_vs_other_semantics"]["first_step_state_diff_gt_1e_9"]
                .as_u64()
                .map_or(usize::MAX, |v| v as usize),
            reward_divergence: e["divergence_vs_other_semantics"]["max_abs_reward_diff"]
                .as_f64()
                .unwrap(),
        })
        .collect()
}

fn pendulum(numerics: Numerics) -> Pendulum {
    Pendulum::new(PendulumParams {
        numerics,
        ..PendulumParams::default()
    })
}

fn state_err(a: PendulumState, b: PendulumState) -> f64 {
    (a.theta - b.theta).abs().max((a.theta_dot - b.theta_dot).abs())
}

/// From every recorded state and action, one step lands on the recorded next state.
fn check_one_step(file: &str, numerics: Numerics) {
    let episodes = load(file);
    assert_eq!(episodes.len(), 8);
    let env = pendulum(numerics);
    let (mut worst_state, mut worst_reward, mut steps) = (0.0f64, 0.0f64, 0);
    for ep in &episodes {
        let mut before = ep.initial_state;
        for t in 0..ep.actions.len() {
            let (next, reward) = env.transition(before, ep.actions[t]);
            let (ds, dr) = (state_err(next, ep.state[t]), (reward - ep.reward[t]).abs());
            assert!(ds <= 1e-14, "{file} episode {} step {t}: state off by {ds:e}", ep.index);
            assert!(
                dr <= 1e-14,
                "{file} episode {} step {t}: reward off by {dr:e}",
                ep.index
            );
            let o = dtpo_core::env::pendulum_observation(next.theta, next.theta_dot);
            assert_eq!(o, ep.obs[t], "{file} episode {} step {t}: observation", ep.index);
            worst_state = worst_state.max(ds);
            worst_reward = worst_reward.max(dr);
            before = ep.state[t];
            steps += 1;
        }
    }
    assert_eq!(steps, 1600);
    eprintln!("{file}: one-step worst state error {worst_state:e}, reward error {worst_reward:e}");
}

/// Whole episodes replayed open loop from the initial state. `cross` compares against the file of
/// the other numerics: rewards may then differ by what the file records between the two.
fn check_replay(file: &str, numerics: Numerics, tolerance: f64, cross: bool) {
    let mut worst = 0.0f64;
    for ep in load(file) {
        let balancing = ep.balancing;
        if balancing && !cross {
            continue;
        }
        let mut env = pendulum(numerics);
        assert_eq!(
            env.reset_to(ep.initial_state),
            ep.initial_obs,
            "episode {} reset obs",
            ep.index
        );
        let reward_tolerance = if cross {
            tolerance.max(ep.reward_divergence * 1.01)
        } else {
            tolerance
        };
        for t in 0..ep.actions.len() {
            if balancing && t >= ep.first_divergence {
                break;
            }
            let step = env.step(&[ep.actions[t]]);
            let ds = state_err(env.state(), ep.state[t]);
            let dr = (step.reward - ep.reward[t]).abs();
            assert!(
                ds <= tolerance && dr <= reward_tolerance,
                "{file} ep {} step {t}: state {ds:e} reward {dr:e}",
                ep.index
            );
            assert_eq!(step.truncated, ep.truncated[t]);
            assert!(!step.terminated);
            worst = worst.max(ds).max(dr);
        }
    }
    eprintln!("{file}: replay worst error {worst:e}");
}

#[test]
fn numpy2_one_step_parity_on_every_recorded_step() {
    check_one_step("pendulum_numpy2.json", Numerics::NumPy2);
}

#[test]
fn numpy2_replays_within_1e_10() {
    check_replay("pendulum_numpy2.json", Numerics::NumPy2, 1e-10, false);
}

#[test]
fn numpy1_one_step_parity_with_float64_numerics() {
    check_one_step("pendulum_numpy1.json", Numerics::Float64);
}

#[test]
fn numpy1_replays_within_1e_10_with_float64_numerics() {
    check_replay("pendulum_numpy1.json", Numerics::Float64, 1e-10, false);
}

/// The default (NumPy 2) numerics against the NumPy 1 file, to the golden README's tolerance:
/// 1e-4 on the open-loop episodes, and on the energy-pump ones up to their recorded divergence step.
#[test]
fn numpy1_file_with_default_numerics_within_readme_tolerance() {
    check_replay("pendulum_numpy1.json", Numerics::NumPy2, 1e-4, true);
}
