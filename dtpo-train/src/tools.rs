//! The command-line tools over the library (`envs`, `eval`, `show`, `check`, `polish`, `fly`,
//! `bench-bridge`; [`routes`]: `polish --thresholds` and `train --algo viper`) and the progress bar: the only part of the library that prints (feature
//! `cli`).

pub mod commands;
pub mod routes;
pub mod signals;
