//! The trainer's view of a plant: any [`dtpo_core::env::Env`] behind one object-safe trait, so
//! that rollouts, evaluation, checkpoints and the command-line tools are written once for every
//! plant, whatever its observation and action sizes.
//!
//! The cost is one virtual call per environment step, which is small beside the tree lookup and
//! the Gaussian draw of the same step; the plant's own arithmetic is the monomorphized `Env`
//! code, so a plant steps bit for bit as it does on its own.

use crate::error::Error;
use crate::rng::TrainRng;
use dtpo_core::env::{ActionSpace, Env};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// A plant's whole state, as checkpoints and fixed start states keep it: the plant's own state
/// type in postcard (exact: floats are stored as their bits), and the steps into the episode.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlantState {
    /// `Env::State`, postcard-encoded.
    pub state: Vec<u8>,
    /// Steps taken in the current episode.
    pub elapsed: u32,
}

impl PlantState {
    /// Encodes a plant's state.
    pub fn encode<S: Serialize>(state: &S, elapsed: u32) -> Self {
        PlantState {
            state: postcard::to_stdvec(state).expect("a plant state is plain data"),
            elapsed,
        }
    }

    /// Decodes it as the plant's state type.
    pub fn decode<S: DeserializeOwned>(&self) -> Result<S, Error> {
        postcard::from_bytes(&self.state).map_err(|e| Error::Plant(format!("not a state of this plant ({e})")))
    }
}

/// What one step did (the observation goes into the caller's buffer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Reward of the step.
    pub reward: f64,
    /// A terminal state was reached (no bootstrap).
    pub terminated: bool,
    /// The time limit was hit.
    pub truncated: bool,
}

impl Transition {
    /// The episode is over.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A plant the trainer can drive. Implemented for every `Env` by [`EnvPlant`]; a plant that is
/// not an `Env` (a simulator in another process) implements it directly.
pub trait Plant: std::fmt::Debug + Send {
    /// The gymnasium id, or the user's name, as tree.json `env`.
    fn id(&self) -> String;
    /// One name per observation dimension (tree.json `features`).
    fn features(&self) -> Vec<String>;
    /// Observation dimensions.
    fn obs_dim(&self) -> usize;
    /// The action space.
    fn action_space(&self) -> ActionSpace<Vec<f32>>;
    /// Lower and upper observation bounds (infinite where the plant declares none).
    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>);
    /// Steps per episode before truncation.
    fn max_episode_steps(&self) -> u32;
    /// gymnasium's solve threshold, if it declares one.
    fn reward_threshold(&self) -> Option<f64>;
    /// Starts an episode from the plant's reset distribution; writes the first observation.
    fn reset(&mut self, rng: &mut TrainRng, obs: &mut [f32]);
    /// The whole state, for a checkpoint or a start state.
    fn save(&self) -> PlantState;
    /// Puts back what [`Plant::save`] returned.
    fn restore(&mut self, state: &PlantState) -> Result<(), Error>;
    /// Writes the observation of the current state.
    fn observation(&self, obs: &mut [f32]);
    /// Values a device measures per step: the firmware's sensor frame size
    /// ([`Env::MEASUREMENTS`] for an `Env`; by default the observation's).
    fn measurement_dim(&self) -> usize {
        self.obs_dim()
    }
    /// Writes what a device measures of the current state (`measurement_dim()` values,
    /// [`Env::measure`] for an `Env`; by default the observation widened to `f64`, exact).
    fn measure(&self, out: &mut [f64]) {
        let mut obs = vec![0.0f32; self.obs_dim()];
        self.observation(&mut obs);
        for (m, o) in out.iter_mut().zip(obs) {
            *m = f64::from(o);
        }
    }
    /// Applies `action` (`action_space().dim()` values) and writes the next observation.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Transition;
    /// A start state (elapsed 0) from JSON: the plant's state type as serde reads it, e.g.
    /// `[θ, θ̇]` or `{"theta": …, "theta_dot": …}` for Pendulum.
    fn state_from_json(&self, value: &serde_json::Value) -> Result<PlantState, Error>;
    /// Environments of this plant in `states` that step together, one message for all of them,
    /// when the plant lives in another process (the gymnasium bridge); `None` (the default) for
    /// an in-process plant, which `rollout` steps one environment at a time as it always has.
    fn lockstep(&self, _states: &[PlantState]) -> Option<Box<dyn Lockstep>> {
        None
    }
    /// A copy of this plant (same parameters and state).
    fn clone_box(&self) -> Box<dyn Plant>;
}

/// Several environments of one plant stepped together (see [`Plant::lockstep`]): environment
/// `i` starts in the `i`-th state it was made from. Observations are `n × obs_dim` row-major,
/// actions `n × actions().dim()`, in the order of `which`.
///
/// A plant in another process cannot return an error from a step (the [`Plant`] methods are
/// infallible because an in-process plant cannot fail); if that process dies, these methods
/// panic with a [`PlantFailure`] payload, before anything is written, so that the command
/// line reports it in one line and the last checkpoint is still the run's.
pub trait Lockstep {
    /// Environments.
    fn len(&self) -> usize;
    /// True when there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes environment `i`'s current observation.
    fn observation(&self, i: usize, obs: &mut [f32]);
    /// Steps the environments `which` with one action row each.
    fn step(&mut self, which: &[usize], actions: &[f32], obs: &mut [f32], out: &mut [Transition]);
    /// Starts new episodes in `which` from the plant's reset distribution, drawing from `rng`
    /// in the order of `which` (so the draws do not depend on how messages are grouped).
    fn reset(&mut self, which: &[usize], rng: &mut TrainRng, obs: &mut [f32]);
    /// Environment `i`'s state.
    fn save(&self, i: usize) -> PlantState;
}

/// The panic payload of a plant whose process died or answered nonsense mid-run: one line
/// saying what happened (`dtpo-train` prints it and exits with code 2).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlantFailure(pub String);

impl std::fmt::Display for PlantFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Clone for Box<dyn Plant> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Any [`Env`] as a [`Plant`].
#[derive(Clone, Debug)]
pub struct EnvPlant<E, const OBS: usize, const ACT: usize> {
    env: E,
}

impl<E, const OBS: usize, const ACT: usize> EnvPlant<E, OBS, ACT>
where
    E: Env<OBS, ACT> + Clone + std::fmt::Debug + Send + 'static,
{
    /// Wraps `env`.
    pub fn new(env: E) -> Self {
        EnvPlant { env }
    }

    /// Wraps `env`, boxed.
    pub fn boxed(env: E) -> Box<dyn Plant> {
        Box::new(Self::new(env))
    }

    /// The plant inside.
    pub fn env(&self) -> &E {
        &self.env
    }
}

impl<E, const OBS: usize, const ACT: usize> Plant for EnvPlant<E, OBS, ACT>
where
    E: Env<OBS, ACT> + Clone + std::fmt::Debug + Send + 'static,
{
    fn id(&self) -> String {
        E::ID.to_owned()
    }

    fn features(&self) -> Vec<String> {
        E::FEATURES.iter().map(|f| (*f).to_owned()).collect()
    }

    fn obs_dim(&self) -> usize {
        OBS
    }

    fn action_space(&self) -> ActionSpace<Vec<f32>> {
        self.env.action_space().to_vec()
    }

    fn observation_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let (lo, hi) = self.env.observation_bounds();
        (lo.to_vec(), hi.to_vec())
    }

    fn max_episode_steps(&self) -> u32 {
        self.env.max_episode_steps()
    }

    fn reward_threshold(&self) -> Option<f64> {
        E::REWARD_THRESHOLD
    }

    fn reset(&mut self, rng: &mut TrainRng, obs: &mut [f32]) {
        obs.copy_from_slice(&self.env.reset(rng));
    }

    fn save(&self) -> PlantState {
        PlantState::encode(&self.env.state(), self.env.elapsed_steps())
    }

    fn restore(&mut self, state: &PlantState) -> Result<(), Error> {
        if state.elapsed > self.env.max_episode_steps() {
            return Err(Error::Plant(format!(
                "{} steps into an episode of at most {}",
                state.elapsed,
                self.env.max_episode_steps()
            )));
        }
        self.env.restore(state.decode()?, state.elapsed);
        Ok(())
    }

    fn observation(&self, obs: &mut [f32]) {
        obs.copy_from_slice(&self.env.observation());
    }

    fn measurement_dim(&self) -> usize {
        E::MEASUREMENTS
    }

    fn measure(&self, out: &mut [f64]) {
        self.env.measure(out);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Transition {
        let action: &[f32; ACT] = action
            .try_into()
            .expect("the trainer sends actions of the plant's size");
        let step = self.env.step(action);
        obs.copy_from_slice(&step.obs);
        Transition {
            reward: step.reward,
            terminated: step.terminated,
            truncated: step.truncated,
        }
    }

    fn state_from_json(&self, value: &serde_json::Value) -> Result<PlantState, Error> {
        let state: E::State = serde_json::from_value(value.clone()).map_err(|e| Error::Plant(e.to_string()))?;
        Ok(PlantState::encode(&state, 0))
    }

    fn clone_box(&self) -> Box<dyn Plant> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, stream};
    use dtpo_core::env::{Pendulum, PendulumState};

    #[test]
    fn a_wrapped_env_steps_exactly_as_the_env() {
        let mut plant = EnvPlant::new(Pendulum::default());
        let mut env = Pendulum::default();
        let mut obs = [0.0f32; 3];
        plant.reset(&mut stream(3, Stream::Rollout, 0), &mut obs);
        assert_eq!(obs, env.reset(&mut stream(3, Stream::Rollout, 0)));
        for t in 0..200 {
            let a = [(t as f32 * 0.37).sin() * 3.0];
            let tr = plant.step(&a, &mut obs);
            let s = env.step(&a);
            assert_eq!(
                (obs, tr.reward, tr.terminated, tr.truncated),
                (s.obs, s.reward, s.terminated, s.truncated)
            );
        }
    }

    #[test]
    fn saved_states_restore_exactly_and_bad_ones_are_refused() {
        let mut plant = EnvPlant::new(Pendulum::default());
        let mut obs = [0.0f32; 3];
        plant.reset(&mut stream(1, Stream::Rollout, 0), &mut obs);
        for _ in 0..17 {
            plant.step(&[0.5], &mut obs);
        }
        let saved = plant.save();
        assert_eq!(saved.elapsed, 17);
        let mut other = EnvPlant::new(Pendulum::default());
        other.restore(&saved).unwrap();
        assert_eq!(other.env().state(), plant.env().state());
        let mut too_long = saved.clone();
        too_long.elapsed = 201;
        assert!(
            other
                .restore(&too_long)
                .unwrap_err()
                .to_string()
                .contains("at most 200")
        );
        let truncated = PlantState {
            state: saved.state[..3].to_vec(),
            elapsed: 0,
        };
        assert!(other.restore(&truncated).is_err());
    }

    #[test]
    fn a_wrapped_env_measures_what_the_env_measures() {
        let mut plant = EnvPlant::new(Pendulum::default());
        let mut obs = [0.0f32; 3];
        plant.reset(&mut stream(2, Stream::Rollout, 0), &mut obs);
        plant.step(&[1.0], &mut obs);
        assert_eq!(plant.measurement_dim(), 2);
        let mut measured = [0.0; 2];
        plant.measure(&mut measured);
        let s = plant.env().state();
        assert_eq!(measured, [s.theta, s.theta_dot]);
    }

    #[test]
    fn start_states_read_from_json_as_pairs_or_objects() {
        let plant = EnvPlant::new(Pendulum::default());
        let pair = plant.state_from_json(&serde_json::json!([1.5, -0.25])).unwrap();
        let object = plant
            .state_from_json(&serde_json::json!({"theta": 1.5, "theta_dot": -0.25}))
            .unwrap();
        assert_eq!(pair, object);
        let s: PendulumState = pair.decode().unwrap();
        assert_eq!((s.theta, s.theta_dot), (1.5, -0.25));
        assert!(plant.state_from_json(&serde_json::json!([1.5])).is_err());
    }
}
