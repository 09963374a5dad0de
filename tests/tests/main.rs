//! One integration-test binary for the whole workspace (one link, shared helpers).

mod util;

mod codegen;
mod pendulum_golden;
