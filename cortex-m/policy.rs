//! The generated policy as a crate of its own, as a firmware would hold it: `dtpo-codegen`'s
//! output (a file of items, named by `DTPO_CM_POLICY` at compile time) and nothing else. A
//! separate crate keeps `act` and `act_fixed` out of line, so that their sizes and instruction
//! counts are theirs alone.
#![no_std]

include!(env!("DTPO_CM_POLICY"));
