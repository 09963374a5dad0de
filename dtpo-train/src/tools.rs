//! The command-line tools over the library (`eval`, `show`, `check`, `polish`, `fly`, `envs`)
//! and the progress bar: the only part of the library that prints (feature `cli`).

pub mod commands;
pub mod signals;
