//! gymnasium's `Acrobot-v1`, reproduced to the floating-point operation.
//!
//! The semantics are those of `gymnasium/envs/classic_control/acrobot.py` under the default
//! `gym.make("Acrobot-v1")` (the same in gymnasium 0.29.1 and 1.x): two links hanging from a pivot,
//! a torque of −1, 0 or +1 on the joint between them.
//!
//! ```text
//! torque = [−1, 0, +1][action]
//! s'     = one classical RK4 step of dt = 0.2 of the "book" dynamics (Sutton & Barto), in f64
//! θ1', θ2' wrapped to [−π, π];  θ̇1' clipped to ±4π, θ̇2' to ±9π
//! terminated = −cos θ1' − cos(θ1' + θ2') > 1          (the tip one link length above the pivot)
//! reward = −1, or 0 on the terminating step
//! obs = [cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2] as f32
//! ```
//!
//! gymnasium draws the reset state U(−0.1, 0.1)⁴ and **casts it to `float32`** before the first
//! step; [`Env::reset`] does the same. NumPy 1 and 2 compute the same: the first step promotes the
//! `float32` state to `f64`. Two last-bit caveats: `sin` and `cos` come from `libm` and may
//! differ from glibc's (NumPy's), which this chaotic plant amplifies over a long episode; and
//! gymnasium computes the *reset* observation's `cos`/`sin` of the `float32` state with NumPy's
//! `float32` routines (about one argument in a thousand comes out one `f32` ulp away from the
//! correctly rounded value that this module computes through `f64`).

use super::numpy::clip;
use super::{ActionSpace, Env, Step, discrete_index, uniform};
use rand_core::Rng;

const PI: f64 = core::f64::consts::PI;

/// Physical constants and limits; [`AcrobotParams::default`] is `Acrobot-v1`.
///
/// The termination height assumes links of length 1, as gymnasium's does; the second link's
/// length is not a parameter (gymnasium's `LINK_LENGTH_2` only draws).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcrobotParams {
    /// Integration time step (one RK4 step per environment step).
    pub dt: f64,
    /// Length of the first link.
    pub link_length_1: f64,
    /// Mass of the first link.
    pub link_mass_1: f64,
    /// Mass of the second link.
    pub link_mass_2: f64,
    /// Position of the first link's centre of mass.
    pub link_com_pos_1: f64,
    /// Position of the second link's centre of mass.
    pub link_com_pos_2: f64,
    /// Moment of inertia of either link.
    pub link_moi: f64,
    /// Gravity (a literal in gymnasium's dynamics).
    pub gravity: f64,
    /// θ̇1 is clipped to ±this.
    pub max_vel_1: f64,
    /// θ̇2 is clipped to ±this.
    pub max_vel_2: f64,
    /// The torque of each action.
    pub torques: [f64; 3],
    /// Each state variable of a reset is uniform in `[−this, this)`, then rounded to `f32`.
    pub reset_bound: f64,
    /// Steps before truncation.
    pub max_episode_steps: u32,
}

impl Default for AcrobotParams {
    fn default() -> Self {
        AcrobotParams {
            dt: 0.2,
            link_length_1: 1.0,
            link_mass_1: 1.0,
            link_mass_2: 1.0,
            link_com_pos_1: 0.5,
            link_com_pos_2: 0.5,
            link_moi: 1.0,
            gravity: 9.8,
            max_vel_1: 4.0 * PI,
            max_vel_2: 9.0 * PI,
            torques: [-1.0, 0.0, 1.0],
            reset_bound: 0.1,
            max_episode_steps: 500,
        }
    }
}

/// The two joint angles (0, 0 is hanging straight down) and their velocities.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct AcrobotState {
    /// Angle of the first link from straight down, radians.
    pub theta1: f64,
    /// Angle of the second link relative to the first, radians.
    pub theta2: f64,
    /// Angular velocity of the first link.
    pub theta1_dot: f64,
    /// Angular velocity of the second joint.
    pub theta2_dot: f64,
}

impl AcrobotState {
    fn to_array(self) -> [f64; 4] {
        [self.theta1, self.theta2, self.theta1_dot, self.theta2_dot]
    }

    fn from_array([theta1, theta2, theta1_dot, theta2_dot]: [f64; 4]) -> Self {
        AcrobotState {
            theta1,
            theta2,
            theta1_dot,
            theta2_dot,
        }
    }
}

/// The observation `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` as `f32`, computed in `f64`.
pub fn acrobot_observation(s: &AcrobotState) -> [f32; 6] {
    [
        libm::cos(s.theta1) as f32,
        libm::sin(s.theta1) as f32,
        libm::cos(s.theta2) as f32,
        libm::sin(s.theta2) as f32,
        s.theta1_dot as f32,
        s.theta2_dot as f32,
    ]
}

/// gymnasium's `wrap(x, m, M)`: add or subtract `M − m` until `m <= x <= M`.
fn wrap(mut x: f64, low: f64, high: f64) -> f64 {
    let span = high - low;
    // gymnasium loops forever on ±∞; NaN and ∞ are left as they are.
    if !x.is_finite() {
        return x;
    }
    while x > high {
        x -= span;
    }
    while x < low {
        x += span;
    }
    x
}

/// The number of actions: torque −1, 0, +1.
const ACTIONS: u32 = 3;

/// gymnasium's `Acrobot-v1` with its time limit.
#[derive(Clone, Debug)]
pub struct Acrobot {
    params: AcrobotParams,
    state: AcrobotState,
    elapsed: u32,
}

impl Default for Acrobot {
    fn default() -> Self {
        Acrobot::new(AcrobotParams::default())
    }
}

impl Acrobot {
    /// An acrobot hanging at rest with the given constants; call `reset` before use.
    pub fn new(params: AcrobotParams) -> Self {
        Acrobot {
            params,
            state: AcrobotState::default(),
            elapsed: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &AcrobotParams {
        &self.params
    }

    /// `[θ̇1, θ̇2, θ̈1, θ̈2]` under `torque`: the "book" equations, in gymnasium's order of
    /// operations. `x**2` is computed as `x·x`, correctly rounded. gymnasium squares NumPy
    /// scalars, which NumPy 2 sends through C's `pow`; glibc's rounds about 8 in 10 000 squares the
    /// other way, so a replay can part there (measured by `scripts/gym_eval.py`: 1 of 1000
    /// episodes of a trained tree).
    fn derivatives(&self, s: [f64; 4], torque: f64) -> [f64; 4] {
        let p = &self.params;
        let (m1, m2, l1, lc1, lc2) = (
            p.link_mass_1,
            p.link_mass_2,
            p.link_length_1,
            p.link_com_pos_1,
            p.link_com_pos_2,
        );
        let (i1, i2, g) = (p.link_moi, p.link_moi, p.gravity);
        let [theta1, theta2, dtheta1, dtheta2] = s;
        let (cos2, sin2) = (libm::cos(theta2), libm::sin(theta2));
        let d1 = m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * cos2) + i1 + i2;
        let d2 = m2 * (lc2 * lc2 + l1 * lc2 * cos2) + i2;
        let phi2 = m2 * lc2 * g * libm::cos(theta1 + theta2 - PI / 2.0);
        let phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * sin2 - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
            + (m1 * lc1 + m2 * l1) * g * libm::cos(theta1 - PI / 2.0)
            + phi2;
        let ddtheta2 = (torque + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * sin2 - phi2)
            / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
        let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
        [dtheta1, dtheta2, ddtheta1, ddtheta2]
    }

    /// One classical RK4 step of `dt` (gymnasium's `rk4` over `[0, dt]`).
    fn rk4(&self, y: [f64; 4], torque: f64) -> [f64; 4] {
        let dt = self.params.dt;
        let half = dt / 2.0;
        let along = |k: &[f64; 4], h: f64| core::array::from_fn(|i| y[i] + h * k[i]);
        let k1 = self.derivatives(y, torque);
        let k2 = self.derivatives(along(&k1, half), torque);
        let k3 = self.derivatives(along(&k2, half), torque);
        let k4 = self.derivatives(along(&k3, dt), torque);
        core::array::from_fn(|i| y[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// Whether the tip is more than one link length above the pivot.
    fn is_terminal(s: &AcrobotState) -> bool {
        -libm::cos(s.theta1) - libm::cos(s.theta2 + s.theta1) > 1.0
    }
}

impl Env<6, 1> for Acrobot {
    type State = AcrobotState;
    const FEATURES: [&'static str; 6] = [
        "cos_theta1",
        "sin_theta1",
        "cos_theta2",
        "sin_theta2",
        "theta1_dot",
        "theta2_dot",
    ];
    const ID: &'static str = "Acrobot-v1";
    const REWARD_THRESHOLD: Option<f64> = Some(-100.0);

    /// gymnasium's `observation_space`: ±1 for the cosines and sines, ±4π and ±9π (as `f32`).
    fn observation_bounds(&self) -> ([f32; 6], [f32; 6]) {
        let p = &self.params;
        let high = [1.0, 1.0, 1.0, 1.0, p.max_vel_1 as f32, p.max_vel_2 as f32];
        (high.map(|h| -h), high)
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Discrete(ACTIONS)
    }

    fn max_episode_steps(&self) -> u32 {
        self.params.max_episode_steps
    }

    /// Each of θ1, θ2, θ̇1, θ̇2 ~ U(−0.1, 0.1) rounded to `f32`, as gymnasium's `reset` (with this
    /// crate's RNG stream).
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 6] {
        let b = self.params.reset_bound;
        let values: [f64; 4] = core::array::from_fn(|_| f64::from(uniform(rng, -b, b) as f32));
        self.reset_to(AcrobotState::from_array(values))
    }

    fn state(&self) -> AcrobotState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: AcrobotState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 6] {
        acrobot_observation(&self.state)
    }

    /// The two angles and their velocities, `[θ1, θ2, θ̇1, θ̇2]`: four sensors for six features.
    const MEASUREMENTS: usize = 4;

    fn measure(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.state.to_array());
    }

    fn observe(m: &[f64]) -> [f32; 6] {
        acrobot_observation(&AcrobotState::from_array([m[0], m[1], m[2], m[3]]))
    }

    /// Applies torque −1 (`[0.0]`), 0 (`[1.0]`) or +1 (`[2.0]`).
    fn step(&mut self, action: &[f32; 1]) -> Step<6> {
        let p = self.params;
        let torque = p.torques[discrete_index(Self::ID, self.action_space(), action)];
        let [theta1, theta2, dtheta1, dtheta2] = self.rk4(self.state.to_array(), torque);
        self.state = AcrobotState {
            theta1: wrap(theta1, -PI, PI),
            theta2: wrap(theta2, -PI, PI),
            theta1_dot: clip(dtheta1, -p.max_vel_1, p.max_vel_1),
            theta2_dot: clip(dtheta2, -p.max_vel_2, p.max_vel_2),
        };
        self.elapsed = self.elapsed.saturating_add(1);
        let terminated = Self::is_terminal(&self.state);
        Step {
            obs: self.observation(),
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            truncated: self.elapsed >= p.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    fn at(theta1: f64, theta2: f64, theta1_dot: f64, theta2_dot: f64) -> Acrobot {
        let mut env = Acrobot::default();
        env.reset_to(AcrobotState {
            theta1,
            theta2,
            theta1_dot,
            theta2_dot,
        });
        env
    }

    #[test]
    fn wrap_adds_whole_turns_and_keeps_the_range() {
        assert_eq!(wrap(0.5, -PI, PI), 0.5);
        assert_eq!(wrap(PI, -PI, PI), PI);
        assert_eq!(wrap(PI + 0.25, -PI, PI), PI + 0.25 - 2.0 * PI);
        assert_eq!(wrap(-PI - 0.25, -PI, PI), -PI - 0.25 + 2.0 * PI);
        assert!((-PI..=PI).contains(&wrap(40.0, -PI, PI)));
        assert!(wrap(f64::NAN, -PI, PI).is_nan());
        assert_eq!(wrap(f64::INFINITY, -PI, PI), f64::INFINITY);
    }

    #[test]
    fn hanging_still_with_no_torque_stays_put_up_to_cos_of_minus_half_pi() {
        let mut env = at(0.0, 0.0, 0.0, 0.0);
        let s = env.step(&[1.0]);
        // gravity enters as cos(θ − π/2), which is 6.1e-17 rather than 0 at θ = 0, as in gymnasium
        assert!(env.state().to_array().iter().all(|v| v.abs() < 1e-16));
        assert_ne!(env.state(), AcrobotState::default());
        assert_eq!([s.obs[0], s.obs[2]], [1.0, 1.0]);
        assert!((s.reward, s.terminated) == (-1.0, false));
    }

    #[test]
    fn velocities_are_clipped_and_angles_wrapped() {
        let p = AcrobotParams::default();
        let mut env = at(3.0, -3.0, 20.0, -40.0);
        env.step(&[2.0]);
        let s = env.state();
        assert!(s.theta1_dot.abs() <= p.max_vel_1 && s.theta2_dot.abs() <= p.max_vel_2);
        assert!((-PI..=PI).contains(&s.theta1) && (-PI..=PI).contains(&s.theta2));
    }

    #[test]
    fn terminal_above_one_link_pays_zero() {
        // Upright first link, second link straight: the tip is 2 above the pivot.
        let mut env = at(PI, 0.0, 0.0, 0.0);
        let s = env.step(&[1.0]);
        assert!(s.terminated && s.reward == 0.0 && !s.truncated);
        // Horizontal first link, second link hanging: height −cos(π/2) − cos(π/2 − π/2)·… ≤ 1.
        assert!(!at(PI / 2.0, PI / 2.0, 0.0, 0.0).step(&[1.0]).terminated);
    }

    #[test]
    fn reset_is_f32_rounded_inside_the_documented_box() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let mut env = Acrobot::default();
        for _ in 0..2000 {
            let obs = env.reset(&mut rng);
            let s = env.state();
            assert_eq!(obs, acrobot_observation(&s));
            for v in s.to_array() {
                assert_eq!(v, f64::from(v as f32));
                assert!((-0.1..=0.1).contains(&v));
            }
        }
    }

    #[test]
    fn restore_mid_episode_replays_the_rest_exactly() {
        crate::env::testing::assert_restore_round_trip(
            Acrobot::default(),
            Acrobot::default,
            AcrobotState {
                theta1: 0.05,
                theta2: -0.02,
                theta1_dot: 0.0,
                theta2_dot: 0.01,
            },
            |t| [((t / 5) % 3) as f32],
        );
    }

    #[test]
    fn spaces_are_gymnasiums() {
        let env = Acrobot::default();
        assert_eq!(env.action_space(), ActionSpace::Discrete(3));
        let (lo, hi) = env.observation_bounds();
        assert_eq!(hi, [1.0, 1.0, 1.0, 1.0, 12.566371, 28.274334]);
        assert_eq!(lo, hi.map(|h| -h));
    }
}
