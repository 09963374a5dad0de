//! The `no_std` core of dtpo: one definition of each plant, the tree policy and its numbers,
//! shared unchanged by the trainer, the code generator, the generated code's tests and the firmware.
//!
//! # Brief overview
//! - [`env`]: the [`Env`] trait (observations, an [`ActionSpace`] that is a box or `Discrete(n)`:
//!   the one type for a plant's actions, also the trainer's; save and restore), gymnasium's classic-control plants to the last bit where `libm` allows —
//!   [`Pendulum`], [`CartPole`], [`Acrobot`], [`MountainCar`], [`MountainCarContinuous`] — and
//!   [`DiscreteActions`], the K evenly spaced commands of the paper's discretization study.
//! - [`tree`]: [`Node`](tree::Node) and [`TreePolicy`](tree::TreePolicy), a validated decision tree whose
//!   inference allocates nothing and cannot panic: `x[f] <= t` goes left, NaN goes right;
//!   [`LeafKind`](tree::LeafKind), what its leaves hold.
//! - [`fixed`]: the quantizer to signed 32-bit fixed point and the integer tree evaluation that decides
//!   exactly as the `f32` tree does on quantized inputs.
//! - [`gaussian`]: the diagonal Gaussian of DTPO-c's leaves (sampling through a `rand_core` RNG,
//!   log-probability).
//! - [`blob`]: a compact postcard encoding of a tree for devices.
//! - [`wire`]: the frames between a controller and its plant (sensor frames of `N`
//!   measurements, actuator frames of `M` commands; postcard, COBS, CRC-16) and the safe answer
//!   to a bad frame.
//! - `format` (feature `alloc`): `tree.json` format 1 — reading, validating, writing; its
//!   `TreeActions` is the file's `action` object (bounds, or a discrete tree's command table).
//!
//! # Features
//! - `alloc`: `tree.json` reading and writing (serde_json), owned trees and blob encoding into a `Vec`.
//! - `std`: implies `alloc`; nothing in the inference path depends on it.
//!
//! With no features the crate needs neither an allocator nor `std`; the firmware example builds it that
//! way into a freestanding binary.
#![no_std]
#![deny(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod blob;
pub mod env;
pub mod fixed;
#[cfg(feature = "alloc")]
pub mod format;
pub mod gaussian;
pub mod tree;
pub mod wire;

pub use env::{
    Acrobot, ActionSpace, CartPole, DiscreteActions, Env, MountainCar, MountainCarContinuous, Pendulum, PendulumState,
    Step,
};
pub use fixed::FixedPoint;
/// The RNG traits [`Env::reset`] takes: a plant in another crate implements `Env` with this
/// crate's `rand_core`, whatever version that crate depends on itself.
pub use rand_core;
pub use tree::{Leaf, LeafKind, Node, TreeError, TreePolicy};
