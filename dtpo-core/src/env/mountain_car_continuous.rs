//! gymnasium's `MountainCarContinuous-v0`, reproduced to the floating-point operation under
//! NumPy 2 or NumPy 1.
//!
//! The semantics are those of `gymnasium/envs/classic_control/continuous_mountain_car.py` under
//! the default `gym.make("MountainCarContinuous-v0")` (the same in gymnasium 0.29.1 and 1.x):
//!
//! ```text
//! force  = min(max(a, −1), 1)                      (Python's min and max: a itself when inside)
//! v'     = v + force·power − 0.0025·cos(3p);  v' clipped to ±0.07
//! p'     = p + v';  p' clipped to [−1.2, 0.6];  v' = 0 if p' = −1.2 and v' < 0
//! terminated = p' ≥ 0.45 and v' ≥ 0
//! reward = 100·[terminated] − 0.1·a²                (the raw, unclipped action)
//! state  = [p', v'] stored as float32;  obs = the state
//! ```
//!
//! The state is a `float64` array after a reset and a `float32` array after every step, and the
//! action a `float32`. What that means for the arithmetic depends on NumPy: under NumPy 2 (NEP 50)
//! an operation between a `float32` and a Python float is `float32`, so from the second step on
//! the step is `float32` arithmetic wherever gymnasium's code has a `float32` operand (and
//! `float64` where it mixes Python floats only, e.g. `0.0025·cos(3p)`); under NumPy 1 all of it is
//! `f64`. [`Numerics`] picks one; `env::numpy::Scalar` applies the promotion rules operation by
//! operation. Which type the state has follows from the step count: `float64` right after a reset
//! ([`Env::reset`], [`Env::reset_to`], or [`Env::restore`] with 0 steps), `float32` otherwise (so
//! a state restored mid-episode is rounded to `f32`, as gymnasium stores it). `cos` comes from
//! `libm` and may differ from glibc's (Python's `math.cos`) in the last bit.

use super::numpy::{Numerics, Scalar};
use super::{ActionSpace, Env, MountainCarState, Step, mountain_car_observation, uniform};
use rand_core::Rng;

/// Constants and limits; [`MountainCarContinuousParams::default`] is `MountainCarContinuous-v0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MountainCarContinuousParams {
    /// The action is clipped to `[min_action, max_action]` for the force (not for the penalty).
    pub min_action: f32,
    /// See `min_action`.
    pub max_action: f32,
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
    /// Velocity change per step of a unit force.
    pub power: f64,
    /// Weight of the hill's slope, `cos(3p)` (a literal in gymnasium's step).
    pub gravity: f64,
    /// Reward for reaching the flag.
    pub goal_reward: f64,
    /// Weight of the squared action in the penalty.
    pub action_cost: f64,
    /// A reset draws the position uniformly from `[low, high)`, at rest.
    pub reset_position: [f64; 2],
    /// Steps before truncation.
    pub max_episode_steps: u32,
    /// NumPy 2 or NumPy 1 rounding (see the module docs).
    pub numerics: Numerics,
}

impl Default for MountainCarContinuousParams {
    fn default() -> Self {
        MountainCarContinuousParams {
            min_action: -1.0,
            max_action: 1.0,
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.45,
            goal_velocity: 0.0,
            power: 0.0015,
            gravity: 0.0025,
            goal_reward: 100.0,
            action_cost: 0.1,
            reset_position: [-0.6, -0.4],
            max_episode_steps: 999,
            numerics: Numerics::NumPy2,
        }
    }
}

/// gymnasium's `MountainCarContinuous-v0` with its time limit.
#[derive(Clone, Debug)]
pub struct MountainCarContinuous {
    params: MountainCarContinuousParams,
    state: MountainCarState,
    elapsed: u32,
}

impl Default for MountainCarContinuous {
    fn default() -> Self {
        MountainCarContinuous::new(MountainCarContinuousParams::default())
    }
}

impl MountainCarContinuous {
    /// A car at rest at position 0 with the given constants; call `reset` before use.
    pub fn new(params: MountainCarContinuousParams) -> Self {
        MountainCarContinuous {
            params,
            state: MountainCarState::default(),
            elapsed: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &MountainCarContinuousParams {
        &self.params
    }

    /// The next position and velocity (unrounded) and whether they are at the flag, in
    /// gymnasium's order of operations and NumPy's types.
    fn advance(&self, state: MountainCarState, action: f32) -> (Scalar, Scalar, bool) {
        use Scalar::{F32, F64, Py};
        let p = &self.params;
        let n = p.numerics;
        let (position, velocity) = if self.elapsed == 0 {
            (F64(state.position), F64(state.velocity))
        } else {
            (F32(state.position as f32), F32(state.velocity as f32))
        };
        let (min_action, max_action) = (Py(f64::from(p.min_action)), Py(f64::from(p.max_action)));
        // min(max(a, min_action), max_action): Python keeps the first argument unless the other
        // is strictly greater (smaller), so NaN passes and a clipped force is the Python float.
        let mut force = F32(action);
        if min_action.gt(force, n) {
            force = min_action;
        }
        if max_action.lt(force, n) {
            force = max_action;
        }
        let slope = Py(p.gravity * libm::cos(Py(3.0).mul(position, n).value()));
        let mut velocity = velocity.add(force.mul(Py(p.power), n).sub(slope, n), n);
        if velocity.gt(Py(p.max_speed), n) {
            velocity = Py(p.max_speed);
        }
        if velocity.lt(Py(-p.max_speed), n) {
            velocity = Py(-p.max_speed);
        }
        let mut position = position.add(velocity, n);
        if position.gt(Py(p.max_position), n) {
            position = Py(p.max_position);
        }
        if position.lt(Py(p.min_position), n) {
            position = Py(p.min_position);
        }
        if position.eq(Py(p.min_position), n) && velocity.lt(Py(0.0), n) {
            velocity = Py(0.0);
        }
        let at_goal = position.ge(Py(p.goal_position), n) && velocity.ge(Py(p.goal_velocity), n);
        (position, velocity, at_goal)
    }
}

impl Env<2, 1> for MountainCarContinuous {
    type State = MountainCarState;
    const FEATURES: [&'static str; 2] = ["position", "velocity"];
    const ID: &'static str = "MountainCarContinuous-v0";
    const REWARD_THRESHOLD: Option<f64> = Some(90.0);

    /// gymnasium's `observation_space`: the track and ±max_speed, as `f32`.
    fn observation_bounds(&self) -> ([f32; 2], [f32; 2]) {
        let p = &self.params;
        (
            [p.min_position as f32, -p.max_speed as f32],
            [p.max_position as f32, p.max_speed as f32],
        )
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Box {
            low: [self.params.min_action],
            high: [self.params.max_action],
        }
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

    fn step(&mut self, action: &[f32; 1]) -> Step<2> {
        let p = self.params;
        let (position, velocity, terminated) = self.advance(self.state, action[0]);
        self.state = MountainCarState {
            position: f64::from(position.to_f32()),
            velocity: f64::from(velocity.to_f32()),
        };
        self.elapsed = self.elapsed.saturating_add(1);
        // math.pow(a, 2): the square of an f32 is exact in f64.
        let a = f64::from(action[0]);
        let goal = if terminated { p.goal_reward } else { 0.0 };
        Step {
            obs: self.observation(),
            reward: goal - a * a * p.action_cost,
            terminated,
            truncated: self.elapsed >= p.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    fn env(numerics: Numerics) -> MountainCarContinuous {
        MountainCarContinuous::new(MountainCarContinuousParams {
            numerics,
            ..MountainCarContinuousParams::default()
        })
    }

    fn stored_f32(s: MountainCarState) -> bool {
        s.position == f64::from(s.position as f32) && s.velocity == f64::from(s.velocity as f32)
    }

    #[test]
    fn the_state_is_stored_as_f32_after_every_step() {
        for numerics in [Numerics::NumPy2, Numerics::Float64] {
            let mut e = env(numerics);
            e.reset_to(MountainCarState {
                position: -0.5123456789012345,
                velocity: 0.0,
            });
            assert!(!stored_f32(e.state()));
            for t in 0..50 {
                let s = e.step(&[if t % 9 < 5 { 0.7 } else { -0.3 }]);
                assert!(stored_f32(e.state()));
                assert_eq!(s.obs, [e.state().position as f32, e.state().velocity as f32]);
            }
        }
    }

    #[test]
    fn the_penalty_uses_the_raw_action_and_the_force_the_clipped_one() {
        let start = MountainCarState {
            position: -0.5,
            velocity: 0.0,
        };
        let (mut a, mut b) = (env(Numerics::NumPy2), env(Numerics::NumPy2));
        a.reset_to(start);
        b.reset_to(start);
        let (sa, sb) = (a.step(&[3.0]), b.step(&[1.0]));
        assert_eq!(a.state(), b.state());
        assert_eq!(sa.reward, -(3.0 * 3.0 * 0.1));
        assert_eq!(sb.reward, -0.1);
    }

    #[test]
    fn the_flag_pays_100_less_the_penalty() {
        let mut e = env(Numerics::NumPy2);
        e.restore(
            MountainCarState {
                position: 0.449,
                velocity: 0.01,
            },
            10,
        );
        let s = e.step(&[0.5]);
        assert!(s.terminated && !s.truncated);
        assert_eq!(s.reward, 100.0 - 0.25 * 0.1);
    }

    #[test]
    fn the_left_wall_stops_the_car_and_speed_is_clipped() {
        for numerics in [Numerics::NumPy2, Numerics::Float64] {
            let mut e = env(numerics);
            e.restore(
                MountainCarState {
                    position: -1.19,
                    velocity: -0.05,
                },
                3,
            );
            e.step(&[-1.0]);
            assert_eq!(
                e.state(),
                MountainCarState {
                    position: f64::from(-1.2f32),
                    velocity: 0.0
                }
            );
            e.restore(
                MountainCarState {
                    position: -1.0,
                    velocity: f64::from(0.0699f32),
                },
                3,
            );
            e.step(&[1.0]);
            assert_eq!(e.state().velocity, f64::from(0.07f32));
        }
    }

    #[test]
    fn numpy2_and_numpy1_numerics_part() {
        let start = MountainCarState {
            position: -0.52,
            velocity: 0.0,
        };
        let (mut a, mut b) = (env(Numerics::NumPy2), env(Numerics::Float64));
        a.reset_to(start);
        b.reset_to(start);
        let mut differ = false;
        for t in 0..200 {
            let action = [libm::sinf(t as f32 * 0.37)];
            a.step(&action);
            b.step(&action);
            differ |= a.state() != b.state();
        }
        assert!(differ, "NumPy 2 rounds in f32 where NumPy 1 does not");
    }

    #[test]
    fn nan_actions_propagate_like_python() {
        let mut e = env(Numerics::NumPy2);
        e.restore(
            MountainCarState {
                position: -0.5,
                velocity: 0.0,
            },
            2,
        );
        let s = e.step(&[f32::NAN]);
        assert!(s.reward.is_nan() && e.state().velocity.is_nan());
    }

    #[test]
    fn reset_draws_inside_the_documented_range_at_rest() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(13);
        let mut e = MountainCarContinuous::default();
        for _ in 0..2000 {
            e.reset(&mut rng);
            let s = e.state();
            assert!((-0.6..-0.4).contains(&s.position) && s.velocity == 0.0);
            assert_eq!(e.elapsed_steps(), 0);
        }
    }

    #[test]
    fn restore_mid_episode_replays_the_rest_exactly() {
        for numerics in [Numerics::NumPy2, Numerics::Float64] {
            crate::env::testing::assert_restore_round_trip(
                env(numerics),
                || env(numerics),
                MountainCarState {
                    position: -0.45,
                    velocity: 0.0,
                },
                |t| [if (t / 30) % 2 == 0 { 1.5 } else { -0.8 }],
            );
        }
    }

    #[test]
    fn spaces_are_gymnasiums() {
        let e = MountainCarContinuous::default();
        assert_eq!(
            e.action_space(),
            ActionSpace::Box {
                low: [-1.0],
                high: [1.0]
            }
        );
        assert_eq!(e.observation_bounds(), ([-1.2, -0.07], [0.6, 0.07]));
        assert_eq!(e.max_episode_steps(), 999);
    }
}
