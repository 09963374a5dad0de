//! One integration-test binary for the whole workspace (one link, shared helpers).

mod util;

mod classic_control_golden;
mod codegen;
mod firmware_loop;
mod old_rustc;
mod pendulum_golden;
