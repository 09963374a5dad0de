//! Plants a policy can control: the [`Env`] trait and its implementations.

mod acrobot;
mod cartpole;
mod discrete;
mod mountain_car;
mod mountain_car_continuous;
mod numpy;
mod pendulum;

pub use acrobot::{Acrobot, AcrobotParams, AcrobotState, acrobot_observation};
pub use cartpole::{CartPole, CartPoleParams, CartPoleState, cartpole_observation};
pub use discrete::{DiscreteActions, InvalidAction, MAX_DISCRETE_ACTIONS};
pub use mountain_car::{MountainCar, MountainCarParams, MountainCarState, mountain_car_observation};
pub use mountain_car_continuous::{MountainCarContinuous, MountainCarContinuousParams};
pub use numpy::Numerics;
pub use pendulum::{Pendulum, PendulumParams, PendulumState, angle_normalize, pendulum_observation};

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
    /// The episode hit its time limit (gymnasium's `TimeLimit`: set even on a terminating step).
    pub truncated: bool,
}

impl<const OBS: usize> Step<OBS> {
    /// The episode is over, for whatever reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The actions a plant accepts, as gymnasium's `action_space` declares them: the one type for a
/// plant's actions in the project. `B` holds the box's bounds: `[f32; ACT]` for an [`Env`] (sizes
/// known at compile time), `Vec<f32>` for the trainer's plants of any size ([`ActionSpace::to_vec`]).
///
/// Every plant is stepped with `&[f32; ACT]`, so one rollout, buffer, wire frame and tree leaf
/// type serves both kinds. A discrete plant has `ACT = 1` and takes action `i` as `[i as f32]`
/// (exact for every index an `f32` can count to, 2²⁴); anything else is outside the space.
/// `Display` prints gymnasium's notation, `Box([-2.0], [2.0])` or `Discrete(3)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionSpace<B> {
    /// Real values, one per dimension; [`Env::step`] clips each to `[low, high]` as the plant's
    /// gymnasium code does (and may use the unclipped value elsewhere, e.g. in a penalty).
    Box {
        /// Lower bound per dimension.
        low: B,
        /// Upper bound per dimension.
        high: B,
    },
    /// Actions `0, 1, …, n − 1` (gymnasium's `Discrete(n)`), each passed as `[i as f32]`.
    Discrete(u32),
}

impl<B> ActionSpace<B> {
    /// The number of actions of a discrete space (`None` for a box).
    pub fn n(&self) -> Option<u32> {
        match self {
            ActionSpace::Discrete(n) => Some(*n),
            ActionSpace::Box { .. } => None,
        }
    }
}

impl<B: AsRef<[f32]>> ActionSpace<B> {
    /// Values per action sent to the plant: the box's dimensions, or 1 for an index.
    pub fn dim(&self) -> usize {
        match self {
            ActionSpace::Box { low, .. } => low.as_ref().len(),
            ActionSpace::Discrete(_) => 1,
        }
    }

    /// The same space with its bounds in `Vec`s, for code that handles plants of any size.
    #[cfg(feature = "alloc")]
    pub fn to_vec(&self) -> ActionSpace<alloc::vec::Vec<f32>> {
        match self {
            ActionSpace::Box { low, high } => ActionSpace::Box {
                low: low.as_ref().to_vec(),
                high: high.as_ref().to_vec(),
            },
            ActionSpace::Discrete(n) => ActionSpace::Discrete(*n),
        }
    }
}

impl<B: AsRef<[f32]>> core::fmt::Display for ActionSpace<B> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ActionSpace::Box { low, high } => write!(f, "Box({:?}, {:?})", low.as_ref(), high.as_ref()),
            ActionSpace::Discrete(n) => write!(f, "Discrete({n})"),
        }
    }
}

impl<const ACT: usize> ActionSpace<[f32; ACT]> {
    /// The index `action` stands for in a discrete space: `Some(i)` exactly when `action` is
    /// `[i as f32]` with `i < n`.
    pub fn index(&self, action: &[f32; ACT]) -> Option<usize> {
        let (ActionSpace::Discrete(n), [a]) = (self, action.as_slice()) else {
            return None;
        };
        let i = *a as u32; // saturating; NaN → 0, caught by the round trip below
        (i < *n && i as f32 == *a).then_some(i as usize)
    }

    /// Whether `action` lies in the space (gymnasium's `action_space.contains`): inside the box
    /// (NaN is not), or a valid index.
    pub fn contains(&self, action: &[f32; ACT]) -> bool {
        match self {
            ActionSpace::Box { low, high } => low.iter().zip(high).zip(action).all(|((l, h), a)| l <= a && a <= h),
            ActionSpace::Discrete(_) => self.index(action).is_some(),
        }
    }
}

/// A plant with `OBS` observation and `ACT` action dimensions, stepped with `f32` actions.
///
/// The state is separate from the observation so that episodes can start from a given state
/// (evaluation on fixed start states, golden-trajectory tests, the firmware loop), and
/// [`state`](Env::state) with [`elapsed_steps`](Env::elapsed_steps) is everything a plant holds:
/// [`restore`](Env::restore) puts it back exactly, mid-episode (checkpoints).
pub trait Env<const OBS: usize, const ACT: usize> {
    /// The full simulator state, without the step count.
    type State: Copy + core::fmt::Debug + PartialEq + serde::Serialize + serde::de::DeserializeOwned;
    /// One name per observation dimension (tree.json `features`).
    const FEATURES: [&'static str; OBS];
    /// The gymnasium id this environment reproduces, for tree.json `env`.
    const ID: &'static str;
    /// gymnasium's `reward_threshold` for [`ID`](Env::ID): the mean return at which it counts as
    /// solved (`None`: gymnasium registers none).
    const REWARD_THRESHOLD: Option<f64>;

    /// Lower and upper observation bounds: gymnasium's `observation_space`, infinite where it is.
    fn observation_bounds(&self) -> ([f32; OBS], [f32; OBS]);
    /// The actions [`Env::step`] accepts.
    fn action_space(&self) -> ActionSpace<[f32; ACT]>;
    /// Lower and upper action bounds: the box's, or `0` and `n − 1` for a discrete space.
    fn action_bounds(&self) -> ([f32; ACT], [f32; ACT]) {
        match self.action_space() {
            ActionSpace::Box { low, high } => (low, high),
            ActionSpace::Discrete(n) => ([0.0; ACT], [n.saturating_sub(1) as f32; ACT]),
        }
    }
    /// Steps per episode before truncation.
    fn max_episode_steps(&self) -> u32;
    /// Starts an episode from a random state drawn with `rng`, from gymnasium's reset
    /// distribution (with this crate's RNG stream, not NumPy's).
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; OBS];
    /// Starts an episode from `state`, as gymnasium's `reset` would have left it.
    fn reset_to(&mut self, state: Self::State) -> [f32; OBS] {
        self.restore(state, 0);
        self.observation()
    }
    /// The current state.
    fn state(&self) -> Self::State;
    /// Steps taken in the current episode.
    fn elapsed_steps(&self) -> u32;
    /// Puts the plant back mid-episode: `state` after `elapsed_steps` steps, as
    /// [`state`](Env::state) and [`elapsed_steps`](Env::elapsed_steps) saved it.
    fn restore(&mut self, state: Self::State, elapsed_steps: u32);
    /// The observation of the current state.
    fn observation(&self) -> [f32; OBS];
    /// Values a device measures per step, [`measure`](Env::measure)'s length: the sensor
    /// frame's size in the firmware loop. By default the observation itself.
    const MEASUREMENTS: usize = OBS;
    /// Writes what a device would measure of the current state into `out`
    /// ([`MEASUREMENTS`](Env::MEASUREMENTS) values): by default the observation, widened to
    /// `f64` (exact). A plant overrides it with its sensors' readings (Pendulum: θ, θ̇) and
    /// [`observe`](Env::observe) with the observation function of them.
    ///
    /// Invariant: `Self::observe(measured)` is [`observation`](Env::observation) bit for bit.
    fn measure(&self, out: &mut [f64]) {
        for (m, o) in out.iter_mut().zip(self.observation()) {
            *m = f64::from(o);
        }
    }
    /// The observation of [`measure`](Env::measure)'s values: what the firmware computes on the
    /// device, so it takes no `self`. By default the measurements narrowed back to `f32`
    /// (exact for the default `measure`).
    ///
    /// # Panics
    /// When `measured` holds fewer than [`MEASUREMENTS`](Env::MEASUREMENTS) values (a
    /// fixed-size caller's bound checks fold away).
    fn observe(measured: &[f64]) -> [f32; OBS] {
        core::array::from_fn(|i| measured[i] as f32)
    }
    /// Applies `action` for one time step.
    ///
    /// # Panics
    /// On a discrete plant, when `action` is not in [`action_space`](Env::action_space) (gymnasium
    /// asserts the same); check with [`ActionSpace::contains`] first if the action is untrusted.
    fn step(&mut self, action: &[f32; ACT]) -> Step<OBS>;
}

/// A uniform `f64` in `[0, 1)` from the top 53 bits of one `u64`.
pub(crate) fn uniform01<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `low + (high − low)·u`, `u` uniform in `[0, 1)`: NumPy's `uniform(low, high)`.
pub(crate) fn uniform<R: Rng + ?Sized>(rng: &mut R, low: f64, high: f64) -> f64 {
    low + (high - low) * uniform01(rng)
}

/// The action index of a discrete plant's `action`.
///
/// # Panics
/// When `action` is not in `space`, naming the plant.
pub(crate) fn discrete_index(id: &str, space: ActionSpace<[f32; 1]>, action: &[f32; 1]) -> usize {
    match space.index(action) {
        Some(i) => i,
        None => panic!("{id}: action {} is not in {space:?}", action[0]),
    }
}

/// Checks shared by the plants' unit tests.
#[cfg(test)]
pub(crate) mod testing {
    use super::Env;

    /// Saving mid-episode and restoring into a fresh plant replays the rest bit for bit, the
    /// truncation step included.
    pub(crate) fn assert_restore_round_trip<E, const OBS: usize, const ACT: usize>(
        mut env: E,
        fresh: impl Fn() -> E,
        start: E::State,
        action: impl Fn(u32) -> [f32; ACT],
    ) where
        E: Env<OBS, ACT>,
    {
        let limit = env.max_episode_steps();
        env.reset_to(start);
        let cut = limit / 3;
        for t in 0..cut {
            env.step(&action(t));
        }
        let (saved, elapsed, seen) = (env.state(), env.elapsed_steps(), env.observation());
        assert_eq!(elapsed, cut);
        let rest = |e: &mut E| -> std::vec::Vec<_> { (cut..limit).map(|t| e.step(&action(t))).collect() };
        let original = rest(&mut env);
        let mut restored = fresh();
        restored.restore(saved, elapsed);
        assert_eq!((restored.state(), restored.observation()), (saved, seen));
        let replayed = rest(&mut restored);
        assert_eq!(original, replayed);
        assert!(replayed.last().unwrap().truncated);
        assert_eq!(restored.elapsed_steps(), limit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    /// `observe(measure(s))` is `observation()` bit for bit, on random resets and the states of
    /// random actions after them, and `measure` writes exactly `MEASUREMENTS` values.
    fn assert_observe_inverts_measure<E: Env<OBS, ACT>, const OBS: usize, const ACT: usize>(mut env: E, seed: u64) {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        let space = env.action_space();
        let mut checked = 0;
        for _ in 0..50 {
            env.reset(&mut rng);
            loop {
                let mut measured = std::vec![f64::NAN; E::MEASUREMENTS + 1];
                env.measure(&mut measured[..E::MEASUREMENTS]);
                assert!(measured[E::MEASUREMENTS].is_nan(), "{}: wrote past MEASUREMENTS", E::ID);
                let observed = E::observe(&measured[..E::MEASUREMENTS]);
                assert_eq!(
                    observed.map(f32::to_bits),
                    env.observation().map(f32::to_bits),
                    "{}: {measured:?}",
                    E::ID
                );
                checked += 1;
                let action = match space {
                    ActionSpace::Box { low, high } => {
                        core::array::from_fn(|i| low[i] + (high[i] - low[i]) * uniform01(&mut rng) as f32)
                    }
                    ActionSpace::Discrete(n) => [(rng.next_u32() % n) as f32; ACT],
                };
                if env.step(&action).done() || checked % 97 == 0 {
                    break;
                }
            }
        }
        assert!(checked > 500, "{}: {checked}", E::ID);
    }

    #[test]
    fn every_plant_observes_its_measurements_as_its_observation() {
        assert_observe_inverts_measure(Pendulum::default(), 1);
        assert_observe_inverts_measure(CartPole::default(), 2);
        assert_observe_inverts_measure(Acrobot::default(), 3);
        assert_observe_inverts_measure(MountainCar::default(), 4);
        assert_observe_inverts_measure(MountainCarContinuous::default(), 5);
        assert_observe_inverts_measure(Widened(Pendulum::default()), 6);
        assert_eq!(
            (Pendulum::MEASUREMENTS, Acrobot::MEASUREMENTS, Widened::MEASUREMENTS),
            (2, 4, 3)
        );
    }

    #[test]
    fn the_default_measurements_are_the_observation_widened_exactly() {
        let mut env = Widened(Pendulum::default());
        env.reset_to(PendulumState {
            theta: 0.3,
            theta_dot: -7.9,
        });
        let mut m = [0.0; 3];
        env.measure(&mut m);
        assert_eq!(m, env.observation().map(f64::from));
        // special values survive the round trip
        let special = [f64::from(f32::MIN_POSITIVE / 4.0), -0.0, f64::from(f32::MAX)];
        assert_eq!(Widened::observe(&special).map(f64::from), special);
        assert!(Widened::observe(&[f64::NAN, 0.0, f64::INFINITY])[0].is_nan());
    }

    /// Pendulum with the default measurements: the observation itself.
    struct Widened(Pendulum);

    impl Env<3, 1> for Widened {
        type State = PendulumState;
        const FEATURES: [&'static str; 3] = Pendulum::FEATURES;
        const ID: &'static str = "Widened";
        const REWARD_THRESHOLD: Option<f64> = None;
        fn observation_bounds(&self) -> ([f32; 3], [f32; 3]) {
            self.0.observation_bounds()
        }
        fn action_space(&self) -> ActionSpace<[f32; 1]> {
            self.0.action_space()
        }
        fn max_episode_steps(&self) -> u32 {
            self.0.max_episode_steps()
        }
        fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 3] {
            self.0.reset(rng)
        }
        fn state(&self) -> PendulumState {
            self.0.state()
        }
        fn elapsed_steps(&self) -> u32 {
            self.0.elapsed_steps()
        }
        fn restore(&mut self, state: PendulumState, elapsed_steps: u32) {
            self.0.restore(state, elapsed_steps);
        }
        fn observation(&self) -> [f32; 3] {
            self.0.observation()
        }
        fn step(&mut self, action: &[f32; 1]) -> Step<3> {
            self.0.step(action)
        }
    }

    #[test]
    fn discrete_index_is_an_exact_in_range_integer() {
        let space = ActionSpace::<[f32; 1]>::Discrete(3);
        assert_eq!(space.index(&[0.0]), Some(0));
        assert_eq!(space.index(&[-0.0]), Some(0));
        assert_eq!(space.index(&[2.0]), Some(2));
        for bad in [3.0, -1.0, 0.5, 1.0000001, f32::NAN, f32::INFINITY, 1e10] {
            assert_eq!(space.index(&[bad]), None, "{bad}");
            assert!(!space.contains(&[bad]));
        }
        assert_eq!(space.n(), Some(3));
        assert_eq!(
            ActionSpace::Box {
                low: [-1.0],
                high: [1.0]
            }
            .index(&[0.0]),
            None
        );
    }

    #[test]
    fn box_contains_is_inclusive_and_rejects_nan() {
        let space = ActionSpace::Box {
            low: [-2.0, 0.0],
            high: [2.0, 1.0],
        };
        assert!(space.contains(&[-2.0, 1.0]));
        assert!(!space.contains(&[2.5, 0.5]));
        assert!(!space.contains(&[f32::NAN, 0.5]));
        assert_eq!(space.n(), None);
    }
}
