//! A teacher that improves a tree by looking ahead in the plant itself: one step of policy
//! iteration by rollouts (Bertsekas' rollout algorithm). In the state the plant is in, every
//! action of a discrete plant is tried once and the given base tree is followed from there to
//! the end of the episode; the label is the action with the largest return (the base tree's own
//! action on a tie, so the label only departs from it where that strictly pays), and VIPER's
//! weight is the exact gap `max_a Q(s, a) − min_a Q(s, a)` of the base tree's returns.
//!
//! The rollout policy is at least as good as its base tree in every state (the base's action is
//! one of those compared), and it sees what a policy-gradient teacher may never reach: on
//! MountainCar-v0 the base tree pushes one way from every start, and the rollout finds for each
//! start position whether the other way reaches the flag sooner. It needs a plant whose state can
//! be saved and restored (every native plant), and costs one episode per action per labelled
//! state.

use super::Teacher;
use crate::sim::plant::Plant;
use crate::sim::policy::Policy;
use dtpo_core::env::ActionSpace;

/// One step of policy iteration by rollouts over a base tree (see the module documentation).
#[derive(Debug)]
pub struct RolloutTeacher {
    base: Policy,
    sim: Box<dyn Plant>,
    n_actions: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    returns: Vec<f64>,
}

impl RolloutTeacher {
    /// The rollout teacher of the tree `base` on `plant`, which must have discrete actions.
    pub fn new(plant: &dyn Plant, base: Policy) -> Result<Self, crate::error::Error> {
        let ActionSpace::Discrete(n) = plant.action_space() else {
            return Err(crate::error::Error::Plant(format!(
                "{}: a rollout teacher needs a plant with discrete actions",
                plant.id()
            )));
        };
        Ok(RolloutTeacher {
            base,
            sim: plant.clone_box(),
            n_actions: n as usize,
            obs: vec![0.0; plant.obs_dim()],
            act: vec![0.0; plant.action_space().dim()],
            returns: vec![0.0; n as usize],
        })
    }

    /// The undiscounted return of taking action `a` in the state `sim` is in, then following
    /// the base tree to the end of the episode.
    fn q(&mut self, a: usize) -> f64 {
        self.act[0] = a as f32;
        let mut step = self.sim.step(&self.act, &mut self.obs);
        let mut ret = step.reward;
        while !step.done() {
            self.base.deterministic_action(&self.obs, &mut self.act);
            step = self.sim.step(&self.act, &mut self.obs);
            ret += step.reward;
        }
        ret
    }
}

impl Teacher for RolloutTeacher {
    /// Without the plant's state there is nothing to look ahead from: the base tree's action.
    fn action(&mut self, obs: &[f32], action: &mut [f32]) {
        self.base.deterministic_action(obs, action);
    }

    fn label(&mut self, plant: &dyn Plant, obs: &[f32], action: &mut [f32]) -> f64 {
        let state = plant.save();
        self.base.deterministic_action(obs, action);
        let base = action[0] as usize;
        for a in 0..self.n_actions {
            if self.sim.restore(&state).is_err() {
                // A plant that cannot go back to its own state cannot be looked ahead in.
                return 1.0;
            }
            self.returns[a] = self.q(a);
        }
        let (mut best, mut max, mut min) = (base, self.returns[base], self.returns[base]);
        for (a, &r) in self.returns.iter().enumerate() {
            if r > max {
                (best, max) = (a, r);
            }
            min = min.min(r);
        }
        action[0] = best as f32;
        let gap = max - min;
        if gap.is_finite() { gap.max(0.0) } else { 0.0 }
    }
}

#[cfg(test)]
pub(crate) mod tests;
