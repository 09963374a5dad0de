//! Plants a policy can control: the [`Env`] trait and its implementations.

mod discrete;
mod pendulum;

pub use discrete::{DiscreteActions, Discretized, InvalidAction, MAX_DISCRETE_ACTIONS};
pub use pendulum::{Numerics, Pendulum, PendulumParams, PendulumState, angle_normalize, pendulum_observation};

use rand_core::Rng;

/// What one step of an environment returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step<const OBS: usize> {
    /// The observation after the step.
    pub obs: [f32; OBS],
    /// The reward of the transition (gymnasium computes it in `f64`).
    pub reward: f64,
    /// The episode ended in a terminal state (Pendulum never terminates).
    pub terminated: bool,
    /// The episode hit its time limit.
    pub truncated: bool,
}

impl<const OBS: usize> Step<OBS> {
    /// The episode is over, for whatever reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A plant with `OBS` observation and `ACT` action dimensions, stepped with `f32` actions.
///
/// The state is separate from the observation so that episodes can start from a given state
/// (evaluation on fixed start states, golden-trajectory tests, the firmware loop).
pub trait Env<const OBS: usize, const ACT: usize> {
    /// The full simulator state.
    type State: Copy + core::fmt::Debug;
    /// One name per observation dimension (tree.json `features`).
    const FEATURES: [&'static str; OBS];
    /// The gymnasium id this environment reproduces, for tree.json `env`.
    const ID: &'static str;

    /// Lower and upper observation bounds.
    fn observation_bounds(&self) -> ([f32; OBS], [f32; OBS]);
    /// Lower and upper action bounds (actions outside are clipped by [`Env::step`]).
    fn action_bounds(&self) -> ([f32; ACT], [f32; ACT]);
    /// Steps per episode before truncation.
    fn max_episode_steps(&self) -> u32;
    /// Starts an episode from a random state drawn with `rng`.
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; OBS];
    /// Starts an episode from `state`.
    fn reset_to(&mut self, state: Self::State) -> [f32; OBS];
    /// The current state.
    fn state(&self) -> Self::State;
    /// The observation of the current state.
    fn observation(&self) -> [f32; OBS];
    /// Applies `action` for one time step.
    fn step(&mut self, action: &[f32; ACT]) -> Step<OBS>;
}

/// A uniform `f64` in `[0, 1)` from the top 53 bits of one `u64`.
pub(crate) fn uniform01<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}
