//! A planar two-link arm in a horizontal plane (no gravity) reaching for a target, as a
//! [`dtpo_core::env::Env`]: two joint torques in, eight observations out.
//!
//! The links are massless with a point mass at the elbow and one at the tip, the textbook
//! two-link model (e.g. Spong, *Robot Modeling and Control*, §6.4 without gravity):
//!
//! ```text
//! M(q) q̈ + c(q, q̇) + b q̇ = τ
//! M11 = (m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 cos q2,  M12 = m2 l2² + m2 l1 l2 cos q2,  M22 = m2 l2²
//! c1  = −m2 l1 l2 sin q2 (2 q̇1 q̇2 + q̇2²),          c2  = m2 l1 l2 sin q2 q̇1²
//! ```
//!
//! stepped by semi-implicit Euler (velocities first, clipped to ±[`MAX_SPEED`], then angles).
//! Everything is `f64` with `libm`'s functions, so a step is the same on every machine and in
//! `no_std`. The reward of a step is the tip's distance to the target after it, negated, less
//! [`TORQUE_COST`] times the sum of the squared (clipped) torques.

use crate::spec::{
    DAMPING, DT, FEATURES, ID, LINK1, LINK2, MASS1, MASS2, MAX_EPISODE_STEPS, MAX_SPEED, MAX_TORQUE, MEASUREMENTS, OBS,
    OBS_HIGH, OBS_LOW, START_ANGLE, TARGET, TARGET_JITTER, TORQUE_COST,
};
use dtpo_core::env::{ActionSpace, Env, Step};
use rand_core::Rng;
use serde::{Deserialize, Serialize};

/// Everything the arm holds but the step count: joint angles (rad, `q2` relative to the upper
/// link), joint speeds (rad/s) and the target (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// Shoulder angle from the x axis.
    pub q1: f64,
    /// Elbow angle, relative to the upper link.
    pub q2: f64,
    /// Shoulder speed.
    pub q1_dot: f64,
    /// Elbow speed.
    pub q2_dot: f64,
    /// The target's x.
    pub target_x: f64,
    /// The target's y.
    pub target_y: f64,
}

impl ArmState {
    /// Where the tip is, (x, y) in m.
    pub fn tip(&self) -> [f64; 2] {
        let q12 = self.q1 + self.q2;
        [
            LINK1 * libm::cos(self.q1) + LINK2 * libm::cos(q12),
            LINK1 * libm::sin(self.q1) + LINK2 * libm::sin(q12),
        ]
    }

    /// The tip's distance to the target, m.
    pub fn distance(&self) -> f64 {
        let [x, y] = self.tip();
        libm::hypot(self.target_x - x, self.target_y - y)
    }
}

/// The arm with its time limit.
#[derive(Clone, Debug, Default)]
pub struct PlanarArm {
    state: ArmState,
    elapsed: u32,
}

/// `[cos q1, sin q1, cos q2, sin q2, q̇1, q̇2, dx, dy]`, `(dx, dy)` the target seen from the
/// tip: angles as cos/sin so that the tree sees no wrap-around.
pub fn arm_observation(s: &ArmState) -> [f32; OBS] {
    let [x, y] = s.tip();
    [
        libm::cos(s.q1),
        libm::sin(s.q1),
        libm::cos(s.q2),
        libm::sin(s.q2),
        s.q1_dot,
        s.q2_dot,
        s.target_x - x,
        s.target_y - y,
    ]
    .map(|v| v as f32)
}

/// A uniform `f64` in `[−half, half)` from the top 53 bits of one `u64`.
fn centred<R: Rng + ?Sized>(rng: &mut R, half: f64) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    half * (2.0 * u - 1.0)
}

impl PlanarArm {
    /// The joint accelerations at `s` under torques `tau` (N·m, already clipped).
    fn acceleration(s: &ArmState, tau: [f64; 2]) -> [f64; 2] {
        let (c2, s2) = (libm::cos(s.q2), libm::sin(s.q2));
        let m11 = (MASS1 + MASS2) * LINK1 * LINK1 + MASS2 * LINK2 * LINK2 + 2.0 * MASS2 * LINK1 * LINK2 * c2;
        let m12 = MASS2 * LINK2 * LINK2 + MASS2 * LINK1 * LINK2 * c2;
        let m22 = MASS2 * LINK2 * LINK2;
        let h = MASS2 * LINK1 * LINK2 * s2;
        let b1 = tau[0] + h * (2.0 * s.q1_dot * s.q2_dot + s.q2_dot * s.q2_dot) - DAMPING * s.q1_dot;
        let b2 = tau[1] - h * s.q1_dot * s.q1_dot - DAMPING * s.q2_dot;
        // det = m2 l1² l2² (m1 + m2 sin² q2) > 0: M is always invertible.
        let det = m11 * m22 - m12 * m12;
        [(m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det]
    }
}

impl Env<OBS, 2> for PlanarArm {
    type State = ArmState;
    const FEATURES: [&'static str; OBS] = FEATURES;
    const ID: &'static str = ID;
    const REWARD_THRESHOLD: Option<f64> = None;

    fn observation_bounds(&self) -> ([f32; OBS], [f32; OBS]) {
        (OBS_LOW, OBS_HIGH)
    }

    fn action_space(&self) -> ActionSpace<[f32; 2]> {
        ActionSpace::Box {
            low: [-MAX_TORQUE; 2],
            high: [MAX_TORQUE; 2],
        }
    }

    fn max_episode_steps(&self) -> u32 {
        MAX_EPISODE_STEPS
    }

    /// Both angles uniform in ±[`START_ANGLE`], at rest; the target [`TARGET`] moved by up to
    /// ±[`TARGET_JITTER`] in x and y.
    fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f32; OBS] {
        let q1 = centred(rng, START_ANGLE);
        let q2 = centred(rng, START_ANGLE);
        let target_x = TARGET[0] + centred(rng, TARGET_JITTER);
        let target_y = TARGET[1] + centred(rng, TARGET_JITTER);
        self.reset_to(ArmState {
            q1,
            q2,
            q1_dot: 0.0,
            q2_dot: 0.0,
            target_x,
            target_y,
        })
    }

    fn state(&self) -> ArmState {
        self.state
    }

    fn elapsed_steps(&self) -> u32 {
        self.elapsed
    }

    fn restore(&mut self, state: ArmState, elapsed_steps: u32) {
        self.state = state;
        self.elapsed = elapsed_steps;
    }

    fn observation(&self) -> [f32; OBS] {
        arm_observation(&self.state)
    }

    /// `[q1, q2, q̇1, q̇2, target_x, target_y]`: the state, as the joints' encoders and the
    /// target's tracker would read it.
    const MEASUREMENTS: usize = MEASUREMENTS;

    fn measure(&self, out: &mut [f64]) {
        let s = &self.state;
        out.copy_from_slice(&[s.q1, s.q2, s.q1_dot, s.q2_dot, s.target_x, s.target_y]);
    }

    /// [`arm_observation`] of the measured state: cos/sin and the tip's position computed on the
    /// device, as in training.
    fn observe(m: &[f64]) -> [f32; OBS] {
        arm_observation(&ArmState {
            q1: m[0],
            q2: m[1],
            q1_dot: m[2],
            q2_dot: m[3],
            target_x: m[4],
            target_y: m[5],
        })
    }

    /// Torques outside ±[`MAX_TORQUE`] are clipped (NaN counts as 0, so that a broken
    /// controller cannot poison the state); the penalty is on the clipped torques, the ones the
    /// motors apply.
    fn step(&mut self, action: &[f32; 2]) -> Step<OBS> {
        let tau = action.map(|a| {
            let a = if a.is_nan() { 0.0 } else { a };
            f64::from(a.clamp(-MAX_TORQUE, MAX_TORQUE))
        });
        let s = &mut self.state;
        let [a1, a2] = Self::acceleration(s, tau);
        s.q1_dot = (s.q1_dot + DT * a1).clamp(-MAX_SPEED, MAX_SPEED);
        s.q2_dot = (s.q2_dot + DT * a2).clamp(-MAX_SPEED, MAX_SPEED);
        s.q1 += DT * s.q1_dot;
        s.q2 += DT * s.q2_dot;
        self.elapsed = self.elapsed.saturating_add(1);
        let reward = -self.state.distance() - TORQUE_COST * (tau[0] * tau[0] + tau[1] * tau[1]);
        Step {
            obs: self.observation(),
            reward,
            terminated: false,
            truncated: self.elapsed >= MAX_EPISODE_STEPS,
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use dtpo_train::rng::{Stream, TrainRng, stream};
    use std::vec::Vec;

    /// The trainer's generator, as training resets the arm with it.
    fn rng(seed: u64) -> TrainRng {
        stream(seed, Stream::Rollout, 0)
    }

    fn inside(obs: &[f32; OBS]) -> bool {
        obs.iter()
            .zip(OBS_LOW.iter().zip(&OBS_HIGH))
            .all(|(o, (l, h))| l <= o && o <= h)
    }

    #[test]
    fn resets_stay_within_the_start_distribution() {
        let mut r = rng(7);
        let mut arm = PlanarArm::default();
        for _ in 0..1000 {
            let obs = arm.reset(&mut r);
            let s = arm.state();
            assert!(s.q1.abs() <= START_ANGLE && s.q2.abs() <= START_ANGLE, "{s:?}");
            assert!((s.target_x - TARGET[0]).abs() <= TARGET_JITTER, "{s:?}");
            assert!((s.target_y - TARGET[1]).abs() <= TARGET_JITTER, "{s:?}");
            assert_eq!((s.q1_dot, s.q2_dot, arm.elapsed_steps()), (0.0, 0.0, 0));
            assert!(inside(&obs), "{obs:?}");
            assert_eq!(obs, arm_observation(&s));
        }
    }

    #[test]
    fn an_episode_truncates_at_the_time_limit_and_never_terminates() {
        let mut arm = PlanarArm::default();
        arm.reset(&mut rng(1));
        for t in 1..=MAX_EPISODE_STEPS {
            // full torques that flip every 30 steps: the joints hit the speed limit
            let sign = if (t / 30) % 2 == 0 { 1.0 } else { -1.0 };
            let step = arm.step(&[sign * 5.0, -sign * 5.0]);
            assert!(!step.terminated);
            assert_eq!(step.truncated, t == MAX_EPISODE_STEPS, "step {t}");
            assert!(inside(&step.obs), "step {t}: {:?}", step.obs);
            // the clipped torques are what is penalized: |τ| = 1 on both joints
            assert_eq!(step.reward, -arm.state().distance() - 2.0 * TORQUE_COST);
        }
    }

    #[test]
    fn a_state_saved_mid_episode_restores_and_replays_exactly() {
        let action = |t: u32| [libm::sinf(t as f32 * 0.1), libm::cosf(t as f32 * 0.07) * 0.8];
        let mut arm = PlanarArm::default();
        arm.reset(&mut rng(3));
        for t in 0..70 {
            arm.step(&action(t));
        }
        let (saved, elapsed) = (arm.state(), arm.elapsed_steps());
        let rest =
            |a: &mut PlanarArm| -> Vec<Step<OBS>> { (70..MAX_EPISODE_STEPS).map(|t| a.step(&action(t))).collect() };
        let original = rest(&mut arm);
        let mut again = PlanarArm::default();
        again.restore(saved, elapsed);
        assert_eq!(again.observation(), arm_observation(&saved));
        assert_eq!(rest(&mut again), original);
        assert!(original.last().unwrap().truncated);
    }

    #[test]
    fn the_device_observes_its_measurements_exactly_as_the_plant_observes() {
        let mut r = rng(5);
        let mut arm = PlanarArm::default();
        for episode in 0..20u32 {
            arm.reset(&mut r);
            for t in 0..MAX_EPISODE_STEPS {
                let mut m = [f64::NAN; MEASUREMENTS];
                arm.measure(&mut m);
                let observed = PlanarArm::observe(&m);
                assert_eq!(observed.map(f32::to_bits), arm.observation().map(f32::to_bits), "{m:?}");
                let phase = (episode * MAX_EPISODE_STEPS + t) as f32;
                arm.step(&[libm::sinf(phase * 0.3) * 1.5, libm::cosf(phase * 0.11)]);
            }
        }
    }

    #[test]
    fn without_torque_a_resting_arm_stays_put_and_nan_is_no_torque() {
        let start = ArmState {
            q1: 0.05,
            q2: -0.02,
            target_x: 0.3,
            target_y: 0.6,
            ..ArmState::default()
        };
        let mut arm = PlanarArm::default();
        arm.reset_to(start);
        let step = arm.step(&[0.0, f32::NAN]);
        assert_eq!(arm.state(), start);
        assert_eq!(step.reward, -start.distance());
    }
}
