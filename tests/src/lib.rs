//! Cross-crate tests live in `tests/`. This library holds what two of them share: the inputs
//! every generated policy is checked on, by `tests/codegen.rs` on the host and by the Cortex-M
//! check (`examples/cortex_m`) on the emulated cores, so that both probe exactly the same way.

pub mod firmware;
pub mod inputs;
