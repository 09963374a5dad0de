//! Stopping a run between iterations: a [`StopFlag`] that the caller sets (from a signal handler,
//! another thread, a UI) and the run loops ([`run::run_to_end_or_stop`](crate::store::run::run_to_end_or_stop),
//! [`baseline_run::run_to_end_every_or_stop`](crate::store::baseline_run::run_to_end_every_or_stop)) read
//! after each iteration's checkpoint: a set flag ends the loop there with [`Stopped`], and the
//! run continues from that checkpoint with `--resume` (or `run::resume`) exactly as if it had
//! never stopped.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A request to stop, shared between whoever asks and the run loop. Cloning shares it.
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicUsize>);

impl StopFlag {
    /// A flag nobody has set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop after the iteration in flight; `reason` is nonzero (the CLI passes
    /// the signal's number: it is [`Stopped::signal`]).
    pub fn stop(&self, reason: usize) {
        self.0.store(reason.max(1), Ordering::SeqCst);
    }

    /// The reason given, once stopped.
    pub fn reason(&self) -> Option<usize> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            r => Some(r),
        }
    }

    /// The shared value itself (0 until stopped), for a signal handler that stores into it.
    pub fn shared(&self) -> Arc<AtomicUsize> {
        Arc::clone(&self.0)
    }
}

/// The run stopped at a [`StopFlag`]'s request, its last iteration's checkpoint written.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "stopped{} after iteration {iteration}, its checkpoint saved; continue with: dtpo-train train --resume {}",
    signal_name(*signal).map_or_else(String::new, |n| format!(" by {n}")),
    dir.display()
)]
pub struct Stopped {
    /// The run directory.
    pub dir: PathBuf,
    /// Iterations done (and in the checkpoint).
    pub iteration: usize,
    /// The flag's reason (a signal number from the CLI).
    pub signal: usize,
}

/// SIGINT and SIGTERM by name (their numbers are the same on every Unix).
fn signal_name(signal: usize) -> Option<&'static str> {
    match signal {
        2 => Some("SIGINT"),
        15 => Some("SIGTERM"),
        _ => None,
    }
}

impl Stopped {
    /// The shell's convention for a process ended by signal N: 128 + N (130 for SIGINT, 143
    /// for SIGTERM); 1 for a reason that is not a signal.
    pub fn exit_code(&self) -> u8 {
        match signal_name(self.signal) {
            Some(_) => 128 + self.signal as u8,
            None => 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flag_is_shared_by_its_clones_and_says_why() {
        let flag = StopFlag::new();
        let other = flag.clone();
        assert_eq!(flag.reason(), None);
        other.stop(15);
        assert_eq!(flag.reason(), Some(15));
        let s = Stopped {
            dir: "runs/x".into(),
            iteration: 3,
            signal: 15,
        };
        assert_eq!(s.exit_code(), 143);
        assert_eq!(
            s.to_string(),
            "stopped by SIGTERM after iteration 3, its checkpoint saved; continue with: dtpo-train train --resume runs/x"
        );
        assert_eq!(Stopped { signal: 2, ..s.clone() }.exit_code(), 130);
        assert_eq!(Stopped { signal: 1, ..s }.exit_code(), 1);
    }
}
