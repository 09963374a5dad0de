//! What kind of run a directory holds, told by its checkpoint's file name.

use std::path::Path;

/// A tree run's resumable state.
pub const TREE_CHECKPOINT: &str = "checkpoint.bin";
/// An RPO/PPO run's resumable state. The name predates PPO; it stays because the run
/// directories and sweeps already on disk carry it.
pub const BASELINE_CHECKPOINT: &str = "rpo-checkpoint.bin";
/// A distillation's resumable state.
pub const DISTILL_CHECKPOINT: &str = "distill-checkpoint.bin";

/// The kinds of run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunKind {
    /// DTPO or DTPO-c ([`crate::store::run`]).
    Tree,
    /// A neural baseline, RPO or PPO ([`crate::store::baseline_run`]).
    Baseline,
    /// A distillation of a baseline teacher into a tree, `--algo viper`
    /// ([`crate::store::distill_run`]).
    Distill,
}

/// The kind of run `dir` holds (`None`: no run has started there).
pub fn run_kind(dir: &Path) -> Option<RunKind> {
    if dir.join(DISTILL_CHECKPOINT).exists() {
        Some(RunKind::Distill)
    } else if dir.join(BASELINE_CHECKPOINT).exists() {
        Some(RunKind::Baseline)
    } else if dir.join(TREE_CHECKPOINT).exists() {
        Some(RunKind::Tree)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_checkpoint_names_its_kind_of_run() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(run_kind(dir.path()), None);
        for (file, kind) in [
            (TREE_CHECKPOINT, RunKind::Tree),
            (BASELINE_CHECKPOINT, RunKind::Baseline),
            (DISTILL_CHECKPOINT, RunKind::Distill),
        ] {
            let d = tempfile::tempdir().unwrap();
            std::fs::write(d.path().join(file), b"").unwrap();
            assert_eq!(run_kind(d.path()), Some(kind), "{file}");
        }
    }
}
