//! What goes to disk: a tree run's directory ([`run`]), an RPO/PPO run's ([`baseline_run`]), a
//! distillation's ([`distill_run`]), the
//! versioned checkpoint envelope ([`checkpoint_file`]), which kind of run a directory holds
//! ([`layout`]), tree.json documents and atomic writes
//! ([`artifacts`]).

pub mod artifacts;
pub mod baseline_run;
pub mod checkpoint_file;
pub mod distill_run;
pub mod layout;
pub mod lock;
pub mod run;
pub mod stop;
