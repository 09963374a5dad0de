//! The paper's study: its experiment grids as restartable child processes ([`sweep`]), the
//! tables and figures of a sweep ([`report`]) and the scripts' studies' tables ([`tables`])
//! (feature `cli`).

pub mod report;
pub mod sweep;
pub mod tables;
