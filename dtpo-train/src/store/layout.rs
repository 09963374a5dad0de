//! What kind of run a directory holds, told by its checkpoint's file name.

use std::path::Path;

/// A tree run's resumable state.
pub const TREE_CHECKPOINT: &str = "checkpoint.bin";
/// An RPO/PPO run's resumable state. The name predates PPO; it stays because the run
/// directories and sweeps already on disk carry it.
pub const BASELINE_CHECKPOINT: &str = "rpo-checkpoint.bin";

/// The two kinds of run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunKind {
    /// DTPO or DTPO-c ([`crate::store::run`]).
    Tree,
    /// A neural baseline, RPO or PPO ([`crate::store::baseline_run`]).
    Baseline,
}

/// The kind of run `dir` holds (`None`: no run has started there).
pub fn run_kind(dir: &Path) -> Option<RunKind> {
    if dir.join(BASELINE_CHECKPOINT).exists() {
        Some(RunKind::Baseline)
    } else if dir.join(TREE_CHECKPOINT).exists() {
        Some(RunKind::Tree)
    } else {
        None
    }
}
