//! The paper's study: its experiment grids as restartable child processes ([`sweep`]) and the
//! tables and figures of a sweep ([`report`]) (feature `cli`).

pub mod report;
pub mod sweep;
