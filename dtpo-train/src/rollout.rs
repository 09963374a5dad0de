//! Stochastic rollouts that carry episodes across iterations, and deterministic evaluation.

use crate::policy::{Policy, tree_input};
use crate::rng::TrainRng;
use dtpo_core::env::{Env, Pendulum, PendulumState};
use dtpo_core::fixed::FixedPoint;
use serde::{Deserialize, Serialize};

/// Observation dimensions of Pendulum.
pub const OBS: usize = 3;

/// One environment of the rollout, as a checkpoint stores it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSlot {
    /// Simulator state.
    pub state: PendulumState,
    /// Steps into the current episode.
    pub elapsed: u32,
    /// Undiscounted return so far in the current episode.
    pub episode_return: f64,
}

/// A batch of `n_steps × n_envs` transitions, `t`-major (`index = t·n_envs + e`).
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// What the tree saw (quantized when the encoding is fixed), `N × OBS`.
    pub obs: Vec<f32>,
    /// DTPO-c: the clipped sampled torque; DTPO: the action index (as `f32`).
    pub actions: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Episode ended after this step (time limit included).
    pub dones: Vec<bool>,
    /// Undiscounted returns of the episodes that ended in this batch.
    pub episode_returns: Vec<f64>,
    /// For every time-limit done, in order: its batch index and the episode's final observation
    /// (what the tree would have seen next, before the reset), for bootstrapping at truncation.
    pub truncations: Vec<(usize, [f32; OBS])>,
}

impl Batch {
    /// Transitions in the batch.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Observation row `i`.
    pub fn obs_row(&self, i: usize) -> &[f32] {
        &self.obs[i * OBS..(i + 1) * OBS]
    }
}

/// Draws a start state the way `Pendulum::reset` does.
pub fn draw_start_state(rng: &mut TrainRng) -> PendulumState {
    let mut env = Pendulum::default();
    env.reset(rng);
    env.state()
}

/// Fresh environments, reset from `rng`.
pub fn new_slots(n_envs: usize, rng: &mut TrainRng) -> Vec<EnvSlot> {
    (0..n_envs)
        .map(|_| EnvSlot {
            state: draw_start_state(rng),
            elapsed: 0,
            episode_return: 0.0,
        })
        .collect()
}

/// Runs `n_steps` steps in every environment with the stochastic policy, resetting finished
/// episodes from `rng` (so episodes continue across iterations).
pub fn collect(
    slots: &mut [EnvSlot],
    policy: &Policy,
    encoding: Option<FixedPoint>,
    n_steps: usize,
    rng: &mut TrainRng,
) -> Batch {
    let n_envs = slots.len();
    let n = n_steps * n_envs;
    let mut batch = Batch {
        obs: Vec::with_capacity(n * OBS),
        actions: Vec::with_capacity(n),
        rewards: Vec::with_capacity(n),
        dones: Vec::with_capacity(n),
        episode_returns: Vec::new(),
        truncations: Vec::new(),
    };
    let mut envs: Vec<Pendulum> = slots
        .iter()
        .map(|s| {
            let mut env = Pendulum::default();
            env.restore(s.state, s.elapsed);
            env
        })
        .collect();
    for _ in 0..n_steps {
        for (env, slot) in envs.iter_mut().zip(slots.iter_mut()) {
            let x = tree_input(env.observation(), encoding);
            let (action, torque) = policy.sample(&x, rng);
            let step = env.step(&[torque]);
            batch.obs.extend_from_slice(&x);
            batch.actions.push(action);
            batch.rewards.push(step.reward);
            batch.dones.push(step.done());
            slot.episode_return += step.reward;
            if step.done() {
                if step.truncated && !step.terminated {
                    let last = batch.rewards.len() - 1;
                    batch.truncations.push((last, tree_input(env.observation(), encoding)));
                }
                batch.episode_returns.push(slot.episode_return);
                slot.episode_return = 0.0;
                env.reset(rng);
            }
        }
    }
    for (env, slot) in envs.iter().zip(slots.iter_mut()) {
        slot.state = env.state();
        slot.elapsed = env.elapsed_steps();
    }
    batch
}

/// Results of a deterministic evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// Undiscounted return per episode, in start-state order.
    pub returns: Vec<f64>,
    /// Discounted return per episode.
    pub discounted: Vec<f64>,
}

impl Evaluation {
    /// Mean undiscounted return.
    pub fn mean_return(&self) -> f64 {
        mean(&self.returns)
    }

    /// Standard error of the mean undiscounted return.
    pub fn sem_return(&self) -> f64 {
        sem(&self.returns)
    }

    /// Mean discounted return.
    pub fn mean_discounted(&self) -> f64 {
        mean(&self.discounted)
    }
}

/// Arithmetic mean (0 for an empty slice).
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Standard error of the mean with the sample (n − 1) standard deviation.
pub fn sem(x: &[f64]) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let m = mean(x);
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (x.len() - 1) as f64;
    (var / x.len() as f64).sqrt()
}

/// Flies the deterministic policy (leaf mean, or argmax action) for one full episode from each
/// start state. This is the one evaluation of the project: training's selection and final report,
/// `dtpo-train eval`, and the firmware loop test all compute returns this way.
pub fn evaluate(policy: &Policy, encoding: Option<FixedPoint>, starts: &[PendulumState], gamma: f64) -> Evaluation {
    evaluate_with(starts, gamma, |obs| {
        policy.deterministic_torque(&tree_input(obs, encoding))
    })
}

/// The evaluation protocol for any deterministic controller: one full Pendulum episode from each
/// start state with the torque `act(obs)` (the neural baselines use this too).
pub fn evaluate_with(starts: &[PendulumState], gamma: f64, mut act: impl FnMut([f32; OBS]) -> f32) -> Evaluation {
    let mut out = Evaluation {
        returns: Vec::with_capacity(starts.len()),
        discounted: Vec::with_capacity(starts.len()),
    };
    let mut env = Pendulum::default();
    for start in starts {
        let mut obs = env.reset_to(*start);
        let (mut ret, mut disc, mut g) = (0.0, 0.0, 1.0);
        loop {
            let step = env.step(&[act(obs)]);
            ret += step.reward;
            disc += g * step.reward;
            g *= gamma;
            obs = step.obs;
            if step.done() {
                break;
            }
        }
        out.returns.push(ret);
        out.discounted.push(disc);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream};

    #[test]
    fn time_limits_record_the_final_observation_before_the_reset() {
        let mut rng = stream(7, Stream::Rollout, 0);
        let mut slots = new_slots(2, &mut rng);
        slots[1].elapsed = 150; // the second env is 50 steps from its time limit
        let policy = Policy::initial_continuous(-2.0, 2.0);
        let batch = collect(&mut slots, &policy, None, 250, &mut rng);
        // Interleaved index t·2 + e: env 1 ends at t = 49 and 249, env 0 at t = 199.
        let ends: Vec<usize> = batch.truncations.iter().map(|(i, _)| *i).collect();
        assert_eq!(ends, vec![49 * 2 + 1, 199 * 2, 249 * 2 + 1]);
        let dones: Vec<usize> = (0..batch.len()).filter(|&i| batch.dones[i]).collect();
        assert_eq!(dones, ends);
        for (i, final_obs) in batch.truncations.iter().filter(|(i, _)| i + 2 < batch.len()) {
            // The next row of that env is the new episode's first observation, not the final one.
            let next = batch.obs_row(i + 2);
            assert_ne!(next, &final_obs[..], "row {i}");
            assert!(final_obs.iter().all(|x| x.is_finite()));
        }
    }
}
