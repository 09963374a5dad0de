//! What goes to disk: a tree run's directory ([`run`]), an RPO/PPO run's ([`baseline_run`]) and a
//! distillation's ([`distill_run`]), the
//! versioned checkpoint envelope ([`checkpoint_file`]), the summary.json both write
//! ([`summary`]), which kind of run a directory holds ([`layout`]), the directory's lock
//! ([`lock`]) and the stop flag ([`stop`]), tree.json documents and atomic writes
//! ([`artifacts`]).

pub mod artifacts;
pub mod baseline_run;
pub mod checkpoint_file;
pub mod distill_run;
pub mod layout;
pub mod lock;
pub mod run;
pub mod stop;
pub mod summary;
