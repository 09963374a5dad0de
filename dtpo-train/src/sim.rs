//! Plants and what runs on them: the object-safe [`plant::Plant`] over any dtpo-core `Env`, the
//! named plants of the command line ([`registry`]), the tree [`policy`], rollouts and the one
//! evaluation protocol ([`rollout`]), and the firmware-in-the-loop rig ([`hil`]).

pub mod deadline;
pub mod failure;
pub mod gym;
pub mod hil;
pub mod plant;
pub mod policy;
pub mod registry;
pub mod rollout;
