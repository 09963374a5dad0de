//! A user's own plant for dtpo, end to end: a planar two-link arm reaching a target
//! ([`arm::PlanarArm`], an [`Env`](dtpo_core::env::Env) with two torques and eight
//! observations), trained by `src/main.rs` with dtpo-train's library API, and its tree compiled
//! to [`policy`] by dtpo-codegen.
//!
//! This library is `#![no_std]` (build it with `default-features = false` to leave out the
//! trainer's dependencies): the plant and the compiled policy are what firmware needs. The
//! README walks through it.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod arm;
pub mod spec;

use dtpo_core::fixed::{self, FixedPoint};
use dtpo_firmware::{Controller, plant_observation};

/// The policy compiled from the checked-in `tree.json` by `build.rs` (dtpo-codegen, laid out
/// over [`spec::OBS_LOW`]..[`spec::OBS_HIGH`]): `act(&[f32; 8]) -> [f32; 2]`, the tree's leaf
/// means, deciding bit for bit as dtpo-core's interpreter.
pub mod policy {
    #![allow(missing_docs)] // generated: its items carry their own comments
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}

/// The format the checked-in tree was trained on (`None`: raw `f32` observations).
pub const TRAINED_FORMAT: Option<FixedPoint> = fixed::trained_format(policy::TRAINED_OBS_FRAC_BITS);

/// The arm's frame buffer: exactly what its frames need (6 measurements, 2 commands).
pub const FRAME_BUFFER: usize = dtpo_core::wire::frame_len(spec::MEASUREMENTS, 2);

/// The arm's controller: 6 measurements in, [`arm::PlanarArm`]'s observation function on the
/// device, the compiled [`policy`] fed as its tree was trained, 2 torques out. The freestanding
/// binary (`src/bin/firmware.rs`) runs it, and so does firmware-example's Cortex-M4F binary
/// (feature `arm`) on its UART's bytes.
#[allow(clippy::type_complexity)] // the sizes are the type
pub fn controller() -> Controller<
    impl Fn(&[f64; spec::MEASUREMENTS]) -> [f32; spec::OBS],
    impl Fn(&[f32; spec::OBS]) -> [f32; 2],
    { spec::MEASUREMENTS },
    { spec::OBS },
    2,
    FRAME_BUFFER,
> {
    Controller::new(
        plant_observation::<arm::PlanarArm, { spec::MEASUREMENTS }, { spec::OBS }, 2>(),
        |obs| fixed::act_as_trained(TRAINED_FORMAT, policy::act, obs),
    )
}
