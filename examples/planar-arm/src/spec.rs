//! The arm's constants and its observation layout, with no dependencies: `build.rs` includes this
//! file too, so that the generated policy is laid out over the same observation box the plant
//! declares.

/// The plant's id (tree.json `env`).
pub const ID: &str = "PlanarArm-v0";

/// Length of the upper link, m.
pub const LINK1: f64 = 0.5;
/// Length of the lower link, m.
pub const LINK2: f64 = 0.5;
/// Point mass at the elbow, kg.
pub const MASS1: f64 = 1.0;
/// Point mass at the tip, kg.
pub const MASS2: f64 = 1.0;
/// Viscous friction at each joint, N·m·s/rad: without it a bang-bang tree would spin the arm up.
pub const DAMPING: f64 = 0.5;
/// Each joint's torque is clipped to ±this, N·m.
pub const MAX_TORQUE: f32 = 1.0;
/// Joint speeds are clipped to ±this, rad/s (so that the observation box is finite).
pub const MAX_SPEED: f64 = 6.0;
/// Integration step, s (semi-implicit Euler).
pub const DT: f64 = 0.05;
/// Steps per episode (10 s).
pub const MAX_EPISODE_STEPS: u32 = 200;
/// Weight of the squared torques in the reward, per (N·m)².
pub const TORQUE_COST: f64 = 0.01;
/// The target's nominal position (x, y), m: reachable (0.67 m from the shoulder, the arm reaches
/// 1 m), off the arm's starting line.
pub const TARGET: [f64; 2] = [0.3, 0.6];
/// A reset moves the target by up to ±this in x and y, m.
pub const TARGET_JITTER: f64 = 0.1;
/// A reset draws both joint angles from ±this, rad, at rest (the arm starts stretched along x).
pub const START_ANGLE: f64 = 0.1;

/// Observation dimensions.
pub const OBS: usize = 8;

/// What the arm's device measures per step: two joint encoders, two joint speeds and the
/// target's position, `[q1, q2, q̇1, q̇2, target_x, target_y]`; the device computes the eight
/// observations from them.
pub const MEASUREMENTS: usize = 6;

/// One name per observation dimension.
pub const FEATURES: [&str; OBS] = ["cos_q1", "sin_q1", "cos_q2", "sin_q2", "q1_dot", "q2_dot", "dx", "dy"];

/// The tip is at most `LINK1 + LINK2` from the shoulder, the target at most |TARGET| + jitter.
const OFFSET: f32 = 2.0;

/// Lower observation bounds.
pub const OBS_LOW: [f32; OBS] = [
    -1.0,
    -1.0,
    -1.0,
    -1.0,
    -MAX_SPEED as f32,
    -MAX_SPEED as f32,
    -OFFSET,
    -OFFSET,
];
/// Upper observation bounds.
pub const OBS_HIGH: [f32; OBS] = [1.0, 1.0, 1.0, 1.0, MAX_SPEED as f32, MAX_SPEED as f32, OFFSET, OFFSET];
