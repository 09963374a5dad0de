//! The command-line tools over the library (`envs`, `eval`, `show`, `check`, `polish`, `fly`,
//! `bench-bridge`; [`routes`]: `polish --thresholds`, `train --algo viper` and a route's
//! refinement stage; [`route`]: the table of which route `train` takes on each plant) and the
//! progress bar: the only part of the library that prints (feature `cli`).

pub mod commands;
pub mod route;
pub mod routes;
pub mod signals;
