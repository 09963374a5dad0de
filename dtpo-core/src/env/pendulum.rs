//! gymnasium's `Pendulum-v1`, reproduced to the floating-point operation.
//!
//! The semantics are those of `gymnasium/envs/classic_control/pendulum.py` under the default
//! `gym.make("Pendulum-v1")` (g = 10, m = l = 1, dt = 0.05, 200-step time limit):
//!
//! ```text
//! u      = clip(a, -2, 2)                              (f32, as np.clip on a float32 array)
//! cost   = angle_normalize(θ)² + 0.1·θ̇² + 0.001·u²     (from the state *before* the step)
//! θ̇'     = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, -8, 8)
//! θ'     = θ + θ̇'·dt                                   (θ is never wrapped)
//! obs    = [cos θ', sin θ', θ̇'] as f32
//! ```
//!
//! Under NumPy ≥ 2 (NEP 50) the products `3·u` and `0.001·u²` with a float32 `u` are rounded to
//! float32; [`Numerics::NumPy2`] (the default) does the same. [`Numerics::Float64`] is plain `f64`
//! math, as NumPy 1 computed it. Everything else is `f64`. `sin` and `cos` come from `libm`, so every
//! target computes the same bits; they may differ from glibc's (used by NumPy) in the last bit.

use super::numpy::{Numerics, clip};
use super::{ActionSpace, Env, Step, uniform01};
use rand_core::Rng;

const PI: f64 = core::f64::consts::PI;

/// Physical constants and limits; [`PendulumParams::default`] is `Pendulum-v1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PendulumParams {
    /// Gravity.
    pub g: f64,
    /// Mass.
    pub m: f64,
    /// Length.
    pub l: f64,
    /// Time step.
    pub dt: f64,
    /// Angular velocity limit (clipped).
    pub max_speed: f64,
    /// Torque limit (actions are clipped to ±this).
    pub max_torque: f32,
    /// Steps before truncation.
    pub max_episode_steps: u32,
    /// Rounding of the torque terms.
    pub numerics: Numerics,
}

impl Default for PendulumParams {
    fn default() -> Self {
        PendulumParams {
            g: 10.0,
            m: 1.0,
            l: 1.0,
            dt: 0.05,
            max_speed: 8.0,
            max_torque: 2.0,
            max_episode_steps: 200,
            numerics: Numerics::NumPy2,
        }
    }
}

/// The pendulum's state: unwrapped angle (0 is upright) and angular velocity.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PendulumState {
    /// Angle in radians, never wrapped.
    pub theta: f64,
    /// Angular velocity in radians per second.
    pub theta_dot: f64,
}

/// gymnasium's `Pendulum-v1` with its time limit.
#[derive(Clone, Debug)]
pub struct Pendulum {
    params: PendulumParams,
    state: PendulumState,
    elapsed: u32,
}

impl Default for Pendulum {
    fn default() -> Self {
        Pendulum::new(PendulumParams::default())
    }
}

/// `((x + π) mod 2π) − π` with NumPy's floored remainder, bit for bit.
pub fn angle_normalize(x: f64) -> f64 {
    numpy_remainder(x + PI, 2.0 * PI) - PI
}

/// NumPy's `np.remainder` for `f64` (`npy_divmod`): `fmod`, then moved to the divisor's sign.
fn numpy_remainder(a: f64, b: f64) -> f64 {
    let m = libm::fmod(a, b);
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) { m + b } else { m }
    } else {
        libm::copysign(0.0, b)
    }
}

/// The observation `[cos θ, sin θ, θ̇]` as `f32`, computed in `f64` with `libm` and then rounded.
///
/// This is the one observation function of the project: the trainer, the evaluation, the firmware
/// (from its measured angle and velocity) and the tests all call it.
pub fn pendulum_observation(theta: f64, theta_dot: f64) -> [f32; 3] {
    [libm::cos(theta) as f32, libm::sin(theta) as f32, theta_dot as f32]
}

impl Pendulum {
    /// A pendulum at rest (θ = 0, upright) with the given constants; call `reset` before use.
    pub fn new(params: PendulumParams) -> Self {
        Pendulum {
            params,
            state: PendulumState::default(),
            elapsed: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &PendulumParams {
        &self.params
    }

    /// The reward and next state for `state` under raw action `action`, without touching `self`.
    pub fn transition(&self, state: PendulumState, action: f32) -> (PendulumState, f64) {
        let p = &self.params;
        let u = clip(action, -p.max_torque, p.max_torque);
        let th = state.theta;
        let thdot = state.theta_dot;
        let gravity = 3.0 * p.g / (2.0 * p.l);
        let inertia = 3.0 / (p.m * p.l * p.l);
        let (torque_cost, torque_accel) = match p.numerics {
            Numerics::NumPy2 => (f64::from(0.001_f32 * (u * u)), f64::from(inertia as f32 * u)),
            Numerics::Float64 => {
                let u = f64::from(u);
                (0.001 * (u * u), inertia * u)
            }
        };
        let an = angle_normalize(th);
        let cost = an * an + 0.1 * (thdot * thdot) + torque_cost;
        let new_thdot = clip(
            thdot + (gravity * libm::sin(th) + torque_accel) * p.dt,
            -p.max_speed,
            p.max_speed,
        );
        let new_th = th + new_thdot * p.dt;
        (
            PendulumState {
                theta: new_th,
                theta_dot: new_thdot,
            },
            -cost,
        )
    }
}

impl Env<3, 1> for Pendulum {
    type State = PendulumState;
    const FEATURES: [&'static str; 3] = ["cos_theta", "sin_theta", "theta_dot"];
    const ID: &'static str = "Pendulum-v1";
    const REWARD_THRESHOLD: Option<f64> = None;

    fn observation_bounds(&self) -> ([f32; 3], [f32; 3]) {
        let s = self.params.max_speed as f32;
        ([-1.0, -1.0, -s], [1.0, 1.0, s])
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Box {
            low: [-self.params.max_torque],
            high: [self.params.max_torque],
        }
    }

    fn max_episode_steps(&self) -> u32 {
        self.params.max_episode_steps
    }

    /// θ ~ U(−π, π), θ̇ ~ U(−1, 1), as gymnasium's `reset` (with this crate's RNG stream).
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 3] {
        let theta = -PI + 2.0 * PI * uniform01(rng);
        let theta_dot = -1.0 + 2.0 * uniform01(rng);
        self.reset_to(PendulumState { theta, theta_dot })
    }

    fn state(&self) -> PendulumState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: PendulumState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 3] {
        pendulum_observation(self.state.theta, self.state.theta_dot)
    }

    /// An encoder and a gyro: `[θ, θ̇]`.
    const MEASUREMENTS: usize = 2;

    fn measure(&self, out: &mut [f64]) {
        out.copy_from_slice(&[self.state.theta, self.state.theta_dot]);
    }

    fn observe(measured: &[f64]) -> [f32; 3] {
        pendulum_observation(measured[0], measured[1])
    }

    fn step(&mut self, action: &[f32; 1]) -> Step<3> {
        let (next, reward) = self.transition(self.state, action[0]);
        self.state = next;
        self.elapsed = self.elapsed.saturating_add(1);
        Step {
            obs: self.observation(),
            reward,
            terminated: false,
            truncated: self.elapsed >= self.params.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_matches_numpy_floored_remainder() {
        assert_eq!(angle_normalize(0.0), 0.0);
        // (π + π) mod 2π = 0 → −π
        assert_eq!(angle_normalize(PI), -PI);
        assert!((angle_normalize(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
        assert!((angle_normalize(-PI - 0.25) - (PI - 0.25)).abs() < 1e-12);
        assert!(angle_normalize(-7.0) >= -PI && angle_normalize(-7.0) < PI);
    }

    #[test]
    fn reward_uses_the_state_before_the_step_and_clipped_torque() {
        let mut env = Pendulum::default();
        env.reset_to(PendulumState {
            theta: 0.5,
            theta_dot: -1.0,
        });
        let s = env.step(&[5.0]);
        let expected = -(0.25 + 0.1 + f64::from(0.001_f32 * 4.0));
        assert_eq!(s.reward, expected);
        // the velocity moved first, then the angle with the new velocity
        let st = env.state();
        let thdot = -1.0 + (15.0 * libm::sin(0.5) + 6.0) * 0.05;
        assert_eq!(st.theta_dot, thdot);
        assert_eq!(st.theta, 0.5 + thdot * 0.05);
    }

    #[test]
    fn velocity_is_clipped_and_episode_truncates_at_200() {
        let mut env = Pendulum::default();
        env.reset_to(PendulumState {
            theta: 1.5,
            theta_dot: 7.99,
        });
        let s = env.step(&[2.0]);
        assert_eq!(env.state().theta_dot, 8.0);
        assert!(!s.truncated);
        let mut last = s;
        for _ in 1..200 {
            last = env.step(&[0.0]);
        }
        assert!(last.truncated && !last.terminated);
    }

    #[test]
    fn nan_torque_propagates_like_numpy() {
        let mut env = Pendulum::default();
        env.reset_to(PendulumState {
            theta: 0.1,
            theta_dot: 0.0,
        });
        let s = env.step(&[f32::NAN]);
        assert!(s.reward.is_nan());
    }

    #[test]
    fn restore_mid_episode_replays_the_rest_exactly() {
        crate::env::testing::assert_restore_round_trip(
            Pendulum::default(),
            Pendulum::default,
            PendulumState {
                theta: 2.5,
                theta_dot: -0.5,
            },
            |t| [if t % 7 < 3 { 2.5 } else { -1.25 }],
        );
    }

    #[test]
    fn reset_draws_inside_the_documented_box() {
        use rand_core::SeedableRng;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let mut env = Pendulum::default();
        for _ in 0..1000 {
            env.reset(&mut rng);
            let s = env.state();
            assert!((-PI..PI).contains(&s.theta));
            assert!((-1.0..1.0).contains(&s.theta_dot));
        }
    }
}
