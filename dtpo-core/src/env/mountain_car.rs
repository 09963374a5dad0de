//! gymnasium's `MountainCar-v0`, reproduced to the floating-point operation.
//!
//! The semantics are those of `gymnasium/envs/classic_control/mountain_car.py` under the default
//! `gym.make("MountainCar-v0")` (the same in gymnasium 0.29.1 and 1.x), all in `f64`:
//!
//! ```text
//! v' = clip(v + ((a − 1)·force + cos(3p)·(−gravity)), −0.07, 0.07)       (a ∈ {0, 1, 2}, the old p)
//! p' = clip(p + v', −1.2, 0.6);  v' = 0 if p' = −1.2 and v' < 0           (the left wall)
//! terminated = p' ≥ 0.5 and v' ≥ 0;  reward −1
//! obs = [p', v'] as f32
//! ```
//!
//! NumPy 1 and 2 compute the same: nothing here is `float32` before the observation. `cos` comes
//! from `libm` and may differ from glibc's (Python's `math.cos`) in the last bit.

use super::numpy::clip;
use super::{ActionSpace, Env, Step, discrete_index, uniform};
use rand_core::Rng;

/// Constants and limits; [`MountainCarParams::default`] is `MountainCar-v0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountainCarParams {
    /// The left wall.
    pub min_position: f64,
    /// The right end of the track.
    pub max_position: f64,
    /// The velocity is clipped to ±this.
    pub max_speed: f64,
    /// The flag: the episode terminates at or beyond it…
    pub goal_position: f64,
    /// … moving right at least this fast.
    pub goal_velocity: f64,
    /// Velocity change per step of a push.
    pub force: f64,
    /// Weight of the hill's slope, `cos(3p)`.
    pub gravity: f64,
    /// A reset draws the position uniformly from `[low, high)`, at rest.
    pub reset_position: [f64; 2],
    /// Steps before truncation.
    pub max_episode_steps: u32,
}

impl Default for MountainCarParams {
    fn default() -> Self {
        MountainCarParams {
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.5,
            goal_velocity: 0.0,
            force: 0.001,
            gravity: 0.0025,
            reset_position: [-0.6, -0.4],
            max_episode_steps: 200,
        }
    }
}

/// The car's position on the track and its velocity (also the state of
/// [`MountainCarContinuous`](super::MountainCarContinuous)).
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct MountainCarState {
    /// Position; the valley's bottom is near −0.52, the flag at 0.5 (0.45 for the continuous car).
    pub position: f64,
    /// Velocity, in position units per step.
    pub velocity: f64,
}

impl MountainCarState {
    /// What a device measures, for both mountain cars: `[position, velocity]` (`Env::measure`).
    pub fn measurements(&self) -> [f64; 2] {
        [self.position, self.velocity]
    }

    /// The state back from [`measurements`](Self::measurements) (for `Env::observe`).
    pub fn from_measurements(m: &[f64]) -> Self {
        MountainCarState {
            position: m[0],
            velocity: m[1],
        }
    }
}

/// The observation `[position, velocity]` as `f32`, for both mountain cars.
pub fn mountain_car_observation(s: &MountainCarState) -> [f32; 2] {
    [s.position as f32, s.velocity as f32]
}

/// The number of actions: push left, do nothing, push right.
const ACTIONS: u32 = 3;

/// gymnasium's `MountainCar-v0` with its time limit.
#[derive(Clone, Debug)]
pub struct MountainCar {
    params: MountainCarParams,
    state: MountainCarState,
    elapsed: u32,
}

impl Default for MountainCar {
    fn default() -> Self {
        MountainCar::new(MountainCarParams::default())
    }
}

impl MountainCar {
    /// A car at rest at position 0 with the given constants; call `reset` before use.
    pub fn new(params: MountainCarParams) -> Self {
        MountainCar {
            params,
            state: MountainCarState::default(),
            elapsed: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &MountainCarParams {
        &self.params
    }
}

impl Env<2, 1> for MountainCar {
    type State = MountainCarState;
    const FEATURES: [&'static str; 2] = ["position", "velocity"];
    const ID: &'static str = "MountainCar-v0";
    const REWARD_THRESHOLD: Option<f64> = Some(-110.0);

    /// gymnasium's `observation_space`: the track and ±max_speed, as `f32`.
    fn observation_bounds(&self) -> ([f32; 2], [f32; 2]) {
        let p = &self.params;
        (
            [p.min_position as f32, -p.max_speed as f32],
            [p.max_position as f32, p.max_speed as f32],
        )
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Discrete(ACTIONS)
    }

    fn max_episode_steps(&self) -> u32 {
        self.params.max_episode_steps
    }

    /// Position ~ U(−0.6, −0.4), at rest, as gymnasium's `reset` (with this crate's RNG stream).
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 2] {
        let [low, high] = self.params.reset_position;
        self.reset_to(MountainCarState {
            position: uniform(rng, low, high),
            velocity: 0.0,
        })
    }

    fn state(&self) -> MountainCarState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: MountainCarState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 2] {
        mountain_car_observation(&self.state)
    }

    /// The state in `f64`: `[position, velocity]`.
    const MEASUREMENTS: usize = 2;

    fn measure(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.state.measurements());
    }

    fn observe(m: &[f64]) -> [f32; 2] {
        mountain_car_observation(&MountainCarState::from_measurements(m))
    }

    /// Pushes left (`[0.0]`), not at all (`[1.0]`) or right (`[2.0]`).
    fn step(&mut self, action: &[f32; 1]) -> Step<2> {
        let p = self.params;
        let push = discrete_index(Self::ID, self.action_space(), action) as f64 - 1.0;
        let MountainCarState { position, velocity } = self.state;
        let velocity = clip(
            velocity + (push * p.force + libm::cos(3.0 * position) * -p.gravity),
            -p.max_speed,
            p.max_speed,
        );
        let position = clip(position + velocity, p.min_position, p.max_position);
        let velocity = if position == p.min_position && velocity < 0.0 {
            0.0
        } else {
            velocity
        };
        self.state = MountainCarState { position, velocity };
        self.elapsed = self.elapsed.saturating_add(1);
        Step {
            obs: self.observation(),
            reward: -1.0,
            terminated: position >= p.goal_position && velocity >= p.goal_velocity,
            truncated: self.elapsed >= p.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    fn at(position: f64, velocity: f64) -> MountainCar {
        let mut env = MountainCar::default();
        env.reset_to(MountainCarState { position, velocity });
        env
    }

    #[test]
    fn velocity_moves_first_with_the_old_position() {
        let mut env = at(-0.5, 0.01);
        env.step(&[2.0]);
        let v = 0.01 + (0.001 + libm::cos(-1.5) * -0.0025);
        assert_eq!(env.state().velocity, v);
        assert_eq!(env.state().position, -0.5 + v);
    }

    #[test]
    fn speed_is_clipped_and_the_left_wall_stops_the_car() {
        let mut env = at(-1.0, 0.0699);
        env.step(&[2.0]);
        assert_eq!(env.state().velocity, 0.07);
        let mut env = at(-1.19, -0.05);
        let s = env.step(&[0.0]);
        assert_eq!(
            env.state(),
            MountainCarState {
                position: -1.2,
                velocity: 0.0
            }
        );
        assert_eq!(s.obs, [-1.2, 0.0]);
    }

    #[test]
    fn terminates_at_the_flag_moving_right_only() {
        assert!(at(0.499, 0.005).step(&[2.0]).terminated);
        assert!(!at(0.51, -0.02).step(&[0.0]).terminated);
        let s = at(-0.5, 0.0).step(&[1.0]);
        assert!(!s.terminated && s.reward == -1.0);
        // the right end clips the position; reaching it moving right is the flag
        let mut env = at(0.59, 0.05);
        assert!(env.step(&[2.0]).terminated);
        assert_eq!(env.state().position, 0.6);
    }

    #[test]
    fn reset_draws_inside_the_documented_range_at_rest() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let mut env = MountainCar::default();
        for _ in 0..2000 {
            let obs = env.reset(&mut rng);
            let s = env.state();
            assert!((-0.6..-0.4).contains(&s.position) && s.velocity == 0.0);
            assert_eq!(obs, mountain_car_observation(&s));
        }
    }

    #[test]
    fn restore_mid_episode_replays_the_rest_exactly() {
        crate::env::testing::assert_restore_round_trip(
            MountainCar::default(),
            MountainCar::default,
            MountainCarState {
                position: -0.5,
                velocity: 0.0,
            },
            |t| [((t / 20) % 3) as f32],
        );
    }

    #[test]
    fn spaces_are_gymnasiums() {
        let env = MountainCar::default();
        assert_eq!(env.action_space(), ActionSpace::Discrete(3));
        assert_eq!(env.observation_bounds(), ([-1.2, -0.07], [0.6, 0.07]));
    }
}
