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

/// The policy compiled from the checked-in `tree.json` by `build.rs` (dtpo-codegen, laid out
/// over [`spec::OBS_LOW`]..[`spec::OBS_HIGH`]): `act(&[f32; 8]) -> [f32; 2]`, the tree's leaf
/// means, deciding bit for bit as dtpo-core's interpreter.
pub mod policy {
    #![allow(missing_docs)] // generated: its items carry their own comments
    include!(concat!(env!("OUT_DIR"), "/policy.rs"));
}
