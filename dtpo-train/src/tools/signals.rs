//! SIGINT and SIGTERM during `train`: the first sets the run's [`StopFlag`] (the run ends after
//! the iteration in flight, its checkpoint written, and `dtpo-train` says how to resume and exits
//! with 130 or 143); a second one ends the process at once with the same code, leaving the
//! previous checkpoint intact (every file of a run is replaced atomically, and a metrics row past
//! the checkpoint is dropped on resume). Through `signal-hook`'s flag API: no code of ours runs
//! in the handler.

use crate::store::stop::StopFlag;
use signal_hook::consts::{SIGINT, SIGTERM};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// A flag that SIGINT and SIGTERM set from now on (the signal's number is its reason).
pub fn stop_on_signals() -> std::io::Result<StopFlag> {
    let flag = StopFlag::new();
    let seen = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // In this order for each signal: exit if one came before, then note this one.
        signal_hook::flag::register_conditional_shutdown(signal, 128 + signal, Arc::clone(&seen))?;
        signal_hook::flag::register(signal, Arc::clone(&seen))?;
        signal_hook::flag::register_usize(signal, flag.shared(), signal as usize)?;
    }
    Ok(flag)
}
