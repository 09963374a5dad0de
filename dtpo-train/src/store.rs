//! What goes to disk: a tree run's directory ([`run`]) and an RPO/PPO run's ([`rpo_run`]), the
//! versioned checkpoint envelope ([`checkpoint_file`]), tree.json documents and atomic writes
//! ([`artifacts`]).

pub mod artifacts;
pub mod checkpoint_file;
pub mod lock;
pub mod rpo_run;
pub mod run;
pub mod stop;
