//! gymnasium's `CartPole-v1`, reproduced to the floating-point operation.
//!
//! The semantics are those of `gymnasium/envs/classic_control/cartpole.py` under the default
//! `gym.make("CartPole-v1")` (the same in gymnasium 0.29.1 and 1.x), all in `f64`:
//!
//! ```text
//! F     = +force_mag for action 1, −force_mag for action 0
//! temp  = (F + m_p·l·θ̇²·sin θ) / (m_c + m_p)
//! θ̈     = (g·sin θ − cos θ·temp) / (l·(4/3 − m_p·cos²θ / (m_c + m_p)))
//! ẍ     = temp − m_p·l·θ̈·cos θ / (m_c + m_p)
//! x' = x + τ·ẋ,  ẋ' = ẋ + τ·ẍ,  θ' = θ + τ·θ̇,  θ̇' = θ̇ + τ·θ̈      (explicit Euler: the old ẋ, θ̇)
//! terminated = |x'| > 2.4 or |θ'| > 12·2π/360                       (on the f64 state)
//! reward = 1 on every step, the terminating one included
//! obs = [x', ẋ', θ', θ̇'] as f32
//! ```
//!
//! l is half the pole's length (gymnasium's `length`). NumPy 1 and 2 compute the same: nothing
//! here is `float32` before the observation. `sin` and `cos` come from `libm` and may differ from
//! glibc's (NumPy's) in the last bit.
//!
//! Stepping on after `terminated` is undefined in gymnasium (it warns and pays 0); here the cart
//! keeps moving and each step pays 1.

use super::{ActionSpace, Env, Step, discrete_index, uniform};
use rand_core::Rng;

/// Physical constants and limits; [`CartPoleParams::default`] is `CartPole-v1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartPoleParams {
    /// Gravity.
    pub gravity: f64,
    /// Mass of the cart.
    pub mass_cart: f64,
    /// Mass of the pole.
    pub mass_pole: f64,
    /// Half the pole's length (gymnasium's `length`).
    pub half_length: f64,
    /// Magnitude of the push of either action.
    pub force_mag: f64,
    /// Time step.
    pub tau: f64,
    /// The episode terminates when |θ| exceeds this (radians).
    pub theta_threshold: f64,
    /// The episode terminates when |x| exceeds this.
    pub x_threshold: f64,
    /// Each state variable of a reset is uniform in `[−this, this)`.
    pub reset_bound: f64,
    /// Steps before truncation.
    pub max_episode_steps: u32,
}

impl Default for CartPoleParams {
    fn default() -> Self {
        CartPoleParams {
            gravity: 9.8,
            mass_cart: 1.0,
            mass_pole: 0.1,
            half_length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
            theta_threshold: 12.0 * 2.0 * core::f64::consts::PI / 360.0,
            x_threshold: 2.4,
            reset_bound: 0.05,
            max_episode_steps: 500,
        }
    }
}

/// The cart's position and velocity, the pole's angle (0 is upright) and angular velocity.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CartPoleState {
    /// Cart position.
    pub x: f64,
    /// Cart velocity.
    pub x_dot: f64,
    /// Pole angle in radians.
    pub theta: f64,
    /// Pole angular velocity in radians per second.
    pub theta_dot: f64,
}

/// The number of actions: 0 pushes the cart left, 1 right.
const ACTIONS: u32 = 2;

/// gymnasium's `CartPole-v1` with its time limit.
#[derive(Clone, Debug)]
pub struct CartPole {
    params: CartPoleParams,
    state: CartPoleState,
    elapsed: u32,
}

impl Default for CartPole {
    fn default() -> Self {
        CartPole::new(CartPoleParams::default())
    }
}

/// The observation `[x, ẋ, θ, θ̇]` as `f32`.
pub fn cartpole_observation(s: &CartPoleState) -> [f32; 4] {
    [s.x as f32, s.x_dot as f32, s.theta as f32, s.theta_dot as f32]
}

impl CartPole {
    /// A cart at rest, pole upright, with the given constants; call `reset` before use.
    pub fn new(params: CartPoleParams) -> Self {
        CartPole {
            params,
            state: CartPoleState::default(),
            elapsed: 0,
        }
    }

    /// The constants.
    pub fn params(&self) -> &CartPoleParams {
        &self.params
    }

    /// The state after one Euler step pushing right (`push_right`) or left, in gymnasium's order
    /// of operations.
    fn integrate(&self, s: CartPoleState, push_right: bool) -> CartPoleState {
        let p = &self.params;
        let force = if push_right { p.force_mag } else { -p.force_mag };
        let total_mass = p.mass_pole + p.mass_cart;
        let polemass_length = p.mass_pole * p.half_length;
        let (sin, cos) = (libm::sin(s.theta), libm::cos(s.theta));
        let temp = (force + polemass_length * (s.theta_dot * s.theta_dot) * sin) / total_mass;
        let theta_acc =
            (p.gravity * sin - cos * temp) / (p.half_length * (4.0 / 3.0 - p.mass_pole * (cos * cos) / total_mass));
        let x_acc = temp - polemass_length * theta_acc * cos / total_mass;
        CartPoleState {
            x: s.x + p.tau * s.x_dot,
            x_dot: s.x_dot + p.tau * x_acc,
            theta: s.theta + p.tau * s.theta_dot,
            theta_dot: s.theta_dot + p.tau * theta_acc,
        }
    }

    /// Whether `s` is past a threshold (strictly, as gymnasium compares).
    fn is_terminal(&self, s: &CartPoleState) -> bool {
        let p = &self.params;
        s.x < -p.x_threshold || s.x > p.x_threshold || s.theta < -p.theta_threshold || s.theta > p.theta_threshold
    }
}

impl Env<4, 1> for CartPole {
    type State = CartPoleState;
    const FEATURES: [&'static str; 4] = ["cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"];
    const ID: &'static str = "CartPole-v1";
    const REWARD_THRESHOLD: Option<f64> = Some(475.0);

    /// gymnasium's `observation_space`: ±2·x_threshold, ±2·theta_threshold, unbounded velocities.
    fn observation_bounds(&self) -> ([f32; 4], [f32; 4]) {
        let p = &self.params;
        let high = [
            (p.x_threshold * 2.0) as f32,
            f32::INFINITY,
            (p.theta_threshold * 2.0) as f32,
            f32::INFINITY,
        ];
        (high.map(|h| -h), high)
    }

    fn action_space(&self) -> ActionSpace<[f32; 1]> {
        ActionSpace::Discrete(ACTIONS)
    }

    fn max_episode_steps(&self) -> u32 {
        self.params.max_episode_steps
    }

    /// Each of x, ẋ, θ, θ̇ ~ U(−0.05, 0.05), as gymnasium's `reset` (with this crate's RNG stream).
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; 4] {
        let b = self.params.reset_bound;
        let mut draw = || uniform(rng, -b, b);
        let state = CartPoleState {
            x: draw(),
            x_dot: draw(),
            theta: draw(),
            theta_dot: draw(),
        };
        self.reset_to(state)
    }

    fn state(&self) -> CartPoleState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: CartPoleState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; 4] {
        cartpole_observation(&self.state)
    }

    /// The state in `f64`: `[x, ẋ, θ, θ̇]`.
    const MEASUREMENTS: usize = 4;

    fn measure(&self, out: &mut [f64]) {
        let s = &self.state;
        out.copy_from_slice(&[s.x, s.x_dot, s.theta, s.theta_dot]);
    }

    fn observe(m: &[f64]) -> [f32; 4] {
        cartpole_observation(&CartPoleState {
            x: m[0],
            x_dot: m[1],
            theta: m[2],
            theta_dot: m[3],
        })
    }

    /// Pushes left (`[0.0]`) or right (`[1.0]`).
    fn step(&mut self, action: &[f32; 1]) -> Step<4> {
        let push_right = discrete_index(Self::ID, self.action_space(), action) == 1;
        self.state = self.integrate(self.state, push_right);
        self.elapsed = self.elapsed.saturating_add(1);
        Step {
            obs: self.observation(),
            reward: 1.0,
            terminated: self.is_terminal(&self.state),
            truncated: self.elapsed >= self.params.max_episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    fn at(x: f64, x_dot: f64, theta: f64, theta_dot: f64) -> CartPole {
        let mut env = CartPole::default();
        env.reset_to(CartPoleState {
            x,
            x_dot,
            theta,
            theta_dot,
        });
        env
    }

    #[test]
    fn euler_moves_positions_with_the_old_velocities() {
        let mut env = at(0.1, 0.5, 0.02, -0.3);
        env.step(&[1.0]);
        let s = env.state();
        assert_eq!(s.x, 0.1 + 0.02 * 0.5);
        assert_eq!(s.theta, 0.02 + 0.02 * -0.3);
        assert!(s.x_dot > 0.5, "pushing right speeds the cart up");
    }

    #[test]
    fn terminates_strictly_beyond_the_thresholds_on_the_f64_state() {
        let limit = CartPoleParams::default().theta_threshold;
        // θ' = θ + τ·θ̇ lands exactly on the threshold: not terminal; one ulp beyond: terminal.
        let on = at(0.0, 0.0, limit, 0.0).step(&[0.0]);
        assert!(!on.terminated);
        let beyond = at(0.0, 0.0, f64::from_bits(limit.to_bits() + 1), 0.0).step(&[0.0]);
        assert!(beyond.terminated);
        // The f32 observation of the boundary rounds up past the f64 threshold; the test is on f64.
        assert!(f64::from(limit as f32) > limit);
        let x_out = at(2.4, 1.0, 0.0, 0.0).step(&[1.0]);
        assert!(x_out.terminated && x_out.reward == 1.0);
        assert!(at(-2.4, -1.0, 0.0, 0.0).step(&[0.0]).terminated);
    }

    #[test]
    fn truncates_at_500_even_on_a_terminating_step() {
        let mut env = at(0.0, 0.0, 0.0, 0.0);
        env.restore(
            CartPoleState {
                theta: 0.3,
                ..env.state()
            },
            499,
        );
        let s = env.step(&[0.0]);
        assert!(s.terminated && s.truncated);
    }

    #[test]
    #[should_panic(expected = "CartPole-v1: action 2 is not in Discrete(2)")]
    fn actions_outside_discrete_2_panic() {
        at(0.0, 0.0, 0.0, 0.0).step(&[2.0]);
    }

    #[test]
    fn reset_draws_inside_the_documented_box() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let mut env = CartPole::default();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..2000 {
            let obs = env.reset(&mut rng);
            let s = env.state();
            assert_eq!(obs, cartpole_observation(&s));
            assert_eq!(env.elapsed_steps(), 0);
            for v in [s.x, s.x_dot, s.theta, s.theta_dot] {
                assert!((-0.05..0.05).contains(&v));
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        assert!(lo < -0.049 && hi > 0.049, "the whole box is used: {lo} {hi}");
    }

    #[test]
    fn restore_mid_episode_replays_the_rest_exactly() {
        crate::env::testing::assert_restore_round_trip(
            CartPole::default(),
            CartPole::default,
            CartPoleState {
                x: 0.01,
                x_dot: -0.02,
                theta: 0.03,
                theta_dot: 0.0,
            },
            |t| [(t % 2) as f32],
        );
    }

    #[test]
    fn spaces_and_constants_are_gymnasiums() {
        let env = CartPole::default();
        assert_eq!(env.action_space(), ActionSpace::Discrete(2));
        let (lo, hi) = env.observation_bounds();
        assert_eq!(hi, [4.8, f32::INFINITY, 0.41887903, f32::INFINITY]);
        assert_eq!(lo, hi.map(|h| -h));
        assert_eq!(CartPoleParams::default().theta_threshold, 0.20943951023931953);
    }
}
