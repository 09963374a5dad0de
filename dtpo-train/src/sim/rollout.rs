//! Stochastic rollouts that carry episodes across iterations, and deterministic evaluation, on
//! any [`Plant`].

use crate::rng::{Stream, TrainRng, stream};
use crate::sim::plant::{Lockstep, Plant, PlantState, Transition};
use crate::sim::policy::{Policy, tree_input};
use dtpo_core::fixed::FixedPoint;
use serde::{Deserialize, Serialize};

/// One environment of the rollout, as a checkpoint stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSlot {
    /// The plant's state and the steps into the current episode.
    pub state: PlantState,
    /// Undiscounted return so far in the current episode.
    pub episode_return: f64,
}

/// A batch of `n_steps × n_envs` transitions, `t`-major (`index = t·n_envs + e`).
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Observation width.
    pub obs_dim: usize,
    /// What the tree saw (quantized when the encoding is fixed), `N × obs_dim`.
    pub obs: Vec<f32>,
    /// Values per stored action: the action dimension (DTPO-c) or 1 (DTPO).
    pub action_dim: usize,
    /// DTPO-c: the clipped sampled action; DTPO: the action index (as `f32`); `N × action_dim`.
    pub actions: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Episode ended after this step (time limit included).
    pub dones: Vec<bool>,
    /// Undiscounted returns of the episodes that ended in this batch.
    pub episode_returns: Vec<f64>,
    /// For every time-limit done that is not also a termination, in order: its batch index and
    /// the episode's final observation (what the tree would have seen next, before the reset),
    /// for bootstrapping at truncation.
    pub truncations: Vec<(usize, Vec<f32>)>,
    /// Per environment whose last step did not end its episode: its index and the observation
    /// after that step, to bootstrap the advantage at the batch end.
    pub unfinished: Vec<(usize, Vec<f32>)>,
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
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// Stored action row `i`.
    pub fn action_row(&self, i: usize) -> &[f32] {
        &self.actions[i * self.action_dim..(i + 1) * self.action_dim]
    }
}

/// Draws a start state from the plant's reset distribution.
pub fn draw_start_state(plant: &mut dyn Plant, rng: &mut TrainRng) -> PlantState {
    let mut obs = vec![0.0; plant.obs_dim()];
    plant.reset(rng, &mut obs);
    plant.save()
}

/// `n` start states drawn from the plant's reset distribution with `stream` of `seed`.
pub fn start_states(plant: &dyn Plant, seed: u64, which: Stream, n: usize) -> Vec<PlantState> {
    let mut rng = stream(seed, which, 0);
    let mut scratch = plant.clone_box();
    (0..n).map(|_| draw_start_state(scratch.as_mut(), &mut rng)).collect()
}

/// The start states of the final evaluation, and of `dtpo-train eval --seed`.
pub fn final_start_states(plant: &dyn Plant, seed: u64, n: usize) -> Vec<PlantState> {
    start_states(plant, seed, Stream::FinalEval, n)
}

/// Fresh environments, reset from `rng`.
pub fn new_slots(plant: &dyn Plant, n_envs: usize, rng: &mut TrainRng) -> Vec<EnvSlot> {
    let mut scratch = plant.clone_box();
    (0..n_envs)
        .map(|_| EnvSlot {
            state: draw_start_state(scratch.as_mut(), rng),
            episode_return: 0.0,
        })
        .collect()
}

/// Runs `n_steps` steps in every environment with the stochastic policy, resetting finished
/// episodes from `rng` (so episodes continue across iterations).
pub fn collect(
    plant: &dyn Plant,
    slots: &mut [EnvSlot],
    policy: &Policy,
    encoding: Option<FixedPoint>,
    n_steps: usize,
    rng: &mut TrainRng,
) -> Batch {
    let n_envs = slots.len();
    let n = n_steps * n_envs;
    let (obs_dim, stored_dim) = (plant.obs_dim(), policy.stored_dim());
    let mut batch = Batch {
        obs_dim,
        obs: Vec::with_capacity(n * obs_dim),
        action_dim: stored_dim,
        actions: Vec::with_capacity(n * stored_dim),
        rewards: Vec::with_capacity(n),
        dones: Vec::with_capacity(n),
        ..Batch::default()
    };
    let states: Vec<PlantState> = slots.iter().map(|s| s.state.clone()).collect();
    if let Some(envs) = plant.lockstep(&states) {
        collect_lockstep(envs, slots, policy, encoding, n_steps, rng, &mut batch);
        return batch;
    }
    let mut envs: Vec<Box<dyn Plant>> = slots
        .iter()
        .map(|s| {
            let mut env = plant.clone_box();
            env.restore(&s.state).expect("slots are validated when loaded");
            env
        })
        .collect();
    let mut x = vec![0.0f32; obs_dim];
    let mut stored = vec![0.0f32; stored_dim];
    let mut action = vec![0.0f32; policy.action_dim()];
    let mut next = vec![0.0f32; obs_dim];
    for t in 0..n_steps {
        for (e, (env, slot)) in envs.iter_mut().zip(slots.iter_mut()).enumerate() {
            env.observation(&mut x);
            tree_input(&mut x, encoding);
            policy.sample(&x, rng, &mut stored, &mut action);
            let step = env.step(&action, &mut next);
            batch.obs.extend_from_slice(&x);
            batch.actions.extend_from_slice(&stored);
            batch.rewards.push(step.reward);
            batch.dones.push(step.done());
            slot.episode_return += step.reward;
            if step.done() {
                if step.truncated && !step.terminated {
                    let last = batch.rewards.len() - 1;
                    tree_input(&mut next, encoding);
                    batch.truncations.push((last, next.clone()));
                }
                batch.episode_returns.push(slot.episode_return);
                slot.episode_return = 0.0;
                env.reset(rng, &mut next);
            } else if t + 1 == n_steps {
                tree_input(&mut next, encoding);
                batch.unfinished.push((e, next.clone()));
            }
        }
    }
    for (env, slot) in envs.iter().zip(slots.iter_mut()) {
        slot.state = env.save();
    }
    batch
}

/// [`collect`] on a plant that steps its environments together ([`Plant::lockstep`]): at each
/// step every environment's action is drawn from `rng` in environment order, all of them are
/// stepped in one call, and then the finished ones are reset in environment order from `rng`.
/// The batch has the same layout as the one-at-a-time path's, but the draws come in another
/// order, so the two paths do not give the same batch (native plants keep the other path).
fn collect_lockstep(
    mut envs: Box<dyn Lockstep>,
    slots: &mut [EnvSlot],
    policy: &Policy,
    encoding: Option<FixedPoint>,
    n_steps: usize,
    rng: &mut TrainRng,
    batch: &mut Batch,
) {
    let n_envs = slots.len();
    let obs_dim = batch.obs_dim;
    let act_dim = policy.action_dim();
    let which: Vec<usize> = (0..n_envs).collect();
    let mut cur = vec![0.0f32; n_envs * obs_dim];
    for (e, row) in cur.chunks_exact_mut(obs_dim).enumerate() {
        envs.observation(e, row);
    }
    let mut next = vec![0.0f32; n_envs * obs_dim];
    let mut actions = vec![0.0f32; n_envs * act_dim];
    let mut stored = vec![0.0f32; policy.stored_dim()];
    let mut x = vec![0.0f32; obs_dim];
    let blank = Transition {
        reward: 0.0,
        terminated: false,
        truncated: false,
    };
    let mut steps = vec![blank; n_envs];
    let mut done = Vec::with_capacity(n_envs);
    let mut reset_obs = vec![0.0f32; n_envs * obs_dim];
    for t in 0..n_steps {
        let first = batch.rewards.len();
        for (e, action) in actions.chunks_exact_mut(act_dim).enumerate() {
            x.copy_from_slice(&cur[e * obs_dim..(e + 1) * obs_dim]);
            tree_input(&mut x, encoding);
            policy.sample(&x, rng, &mut stored, action);
            batch.obs.extend_from_slice(&x);
            batch.actions.extend_from_slice(&stored);
        }
        envs.step(&which, &actions, &mut next, &mut steps);
        done.clear();
        for (e, (step, slot)) in steps.iter().zip(slots.iter_mut()).enumerate() {
            let row = &mut next[e * obs_dim..(e + 1) * obs_dim];
            batch.rewards.push(step.reward);
            batch.dones.push(step.done());
            slot.episode_return += step.reward;
            if step.done() {
                if step.truncated && !step.terminated {
                    let mut last = row.to_vec();
                    tree_input(&mut last, encoding);
                    batch.truncations.push((first + e, last));
                }
                batch.episode_returns.push(slot.episode_return);
                slot.episode_return = 0.0;
                done.push(e);
            } else if t + 1 == n_steps {
                let mut last = row.to_vec();
                tree_input(&mut last, encoding);
                batch.unfinished.push((e, last));
            }
        }
        if !done.is_empty() {
            envs.reset(&done, rng, &mut reset_obs);
            for (j, &e) in done.iter().enumerate() {
                next[e * obs_dim..(e + 1) * obs_dim].copy_from_slice(&reset_obs[j * obs_dim..(j + 1) * obs_dim]);
            }
        }
        std::mem::swap(&mut cur, &mut next);
    }
    for (e, slot) in slots.iter_mut().enumerate() {
        slot.state = envs.save(e);
    }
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

/// Simulates the deterministic policy (leaf means, or argmax action) for one full episode from each
/// start state. This is the one evaluation of the project: training's selection and final report,
/// `dtpo-train eval`, and the firmware loop test all compute returns this way.
pub fn evaluate(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    starts: &[PlantState],
    gamma: f64,
) -> Evaluation {
    let mut x = vec![0.0f32; plant.obs_dim()];
    evaluate_with(plant, starts, gamma, |obs, action| {
        x.copy_from_slice(obs);
        tree_input(&mut x, encoding);
        policy.deterministic_action(&x, action);
    })
}

/// The evaluation protocol for any deterministic controller: one full episode from each start
/// state, the controller writing `act(obs, action)` (the neural baselines use this too).
///
/// # Panics
/// If a start state is not one of `plant`'s (start states come from the plant's own
/// [`Plant::save`] or are checked by [`Plant::state_from_json`]).
pub fn evaluate_with(
    plant: &dyn Plant,
    starts: &[PlantState],
    gamma: f64,
    mut act: impl FnMut(&[f32], &mut [f32]),
) -> Evaluation {
    let mut out = Evaluation {
        returns: Vec::with_capacity(starts.len()),
        discounted: Vec::with_capacity(starts.len()),
    };
    if let Some(envs) = plant.lockstep(&starts[..starts.len().min(LOCKSTEP_EPISODES)]) {
        evaluate_lockstep(plant, envs, starts, gamma, &mut act, LOCKSTEP_EPISODES, &mut out);
        return out;
    }
    let mut env = plant.clone_box();
    let mut obs = vec![0.0f32; plant.obs_dim()];
    let mut action = vec![0.0f32; plant.action_space().dim()];
    for start in starts {
        env.restore(start).expect("a start state of this plant");
        env.observation(&mut obs);
        let (mut ret, mut disc, mut g) = (0.0, 0.0, 1.0);
        loop {
            act(&obs, &mut action);
            let step = env.step(&action, &mut obs);
            ret += step.reward;
            disc += g * step.reward;
            g *= gamma;
            if step.done() {
                break;
            }
        }
        out.returns.push(ret);
        out.discounted.push(disc);
    }
    out
}

/// Episodes an evaluation on a lockstep plant simulates at once (each is one environment in the
/// plant's process; more per message amortizes the pipe, fewer bound the process's memory).
pub const LOCKSTEP_EPISODES: usize = 64;

/// [`evaluate_with`] on a lockstep plant: `group` episodes at a time, every unfinished one
/// stepped by one call. A deterministic controller's returns are the same as one episode at a
/// time, bit for bit, whatever `group` is: each episode sees only its own observations.
fn evaluate_lockstep(
    plant: &dyn Plant,
    first: Box<dyn Lockstep>,
    starts: &[PlantState],
    gamma: f64,
    act: &mut dyn FnMut(&[f32], &mut [f32]),
    group: usize,
    out: &mut Evaluation,
) {
    let (obs_dim, act_dim) = (plant.obs_dim(), plant.action_space().dim());
    let mut first = Some(first);
    for chunk in starts.chunks(group.max(1)) {
        let mut envs = match first.take() {
            Some(envs) if envs.len() == chunk.len() => envs,
            _ => plant.lockstep(chunk).expect("a lockstep plant stays one"),
        };
        let n = chunk.len();
        let mut obs = vec![0.0f32; n * obs_dim];
        for (i, row) in obs.chunks_exact_mut(obs_dim).enumerate() {
            envs.observation(i, row);
        }
        let (mut ret, mut disc, mut g) = (vec![0.0; n], vec![0.0; n], vec![1.0; n]);
        let mut active: Vec<usize> = (0..n).collect();
        let mut actions = vec![0.0f32; n * act_dim];
        let mut next = vec![0.0f32; n * obs_dim];
        let blank = Transition {
            reward: 0.0,
            terminated: false,
            truncated: false,
        };
        let mut steps = vec![blank; n];
        while !active.is_empty() {
            for (j, &i) in active.iter().enumerate() {
                act(
                    &obs[i * obs_dim..(i + 1) * obs_dim],
                    &mut actions[j * act_dim..(j + 1) * act_dim],
                );
            }
            let m = active.len();
            envs.step(
                &active,
                &actions[..m * act_dim],
                &mut next[..m * obs_dim],
                &mut steps[..m],
            );
            let mut still = Vec::with_capacity(m);
            for (j, &i) in active.iter().enumerate() {
                let step = steps[j];
                ret[i] += step.reward;
                disc[i] += g[i] * step.reward;
                g[i] *= gamma;
                obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&next[j * obs_dim..(j + 1) * obs_dim]);
                if !step.done() {
                    still.push(i);
                }
            }
            active = still;
        }
        out.returns.extend(ret);
        out.discounted.extend(disc);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream};
    use crate::sim::plant::EnvPlant;
    use dtpo_core::env::Pendulum;

    #[test]
    fn time_limits_record_the_final_observation_before_the_reset() {
        let plant = EnvPlant::new(Pendulum::default());
        let mut rng = stream(7, Stream::Rollout, 0);
        let mut slots = new_slots(&plant, 2, &mut rng);
        slots[1].state.elapsed = 150; // the second env is 50 steps from its time limit
        let policy = Policy::initial_continuous(3, vec![-2.0], vec![2.0]);
        let batch = collect(&plant, &mut slots, &policy, None, 250, &mut rng);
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
        // Env 0 is 50 steps into a new episode at the batch end; env 1 has just finished one.
        assert_eq!(batch.unfinished.len(), 1);
        assert_eq!(batch.unfinished[0].0, 0);
        assert_eq!(slots[0].state.elapsed, 50);
    }
}
