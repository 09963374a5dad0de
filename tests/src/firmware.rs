//! What the firmware loop tests share (`tests/firmware_loop.rs` here, the planar arm's
//! `tests/firmware.rs`): the host guard, and building a freestanding firmware for real.

use std::path::Path;
use std::process::Command;

/// A test that runs a freestanding firmware: an x86-64 Linux binary (its own `_start` and raw
/// syscalls), so on any other host the test is ignored and cargo's summary says why.
#[macro_export]
macro_rules! firmware_test {
    ($(#[doc = $doc:expr])* fn $name:ident() $body:block) => {
        $(#[doc = $doc])*
        #[test]
        #[cfg_attr(
            not(all(target_arch = "x86_64", target_os = "linux")),
            ignore = "the firmware is a freestanding x86-64 Linux binary; this host cannot run it"
        )]
        fn $name() $body
    };
}

/// `cargo build -q <args> --target-dir <target>` from the workspace `root`, with `DTPO_POLICY`
/// set to `policy` or removed (a build of its own target dir needs no lock of the outer cargo's).
///
/// # Panics
/// When the build fails, naming `what`.
pub fn build_firmware(root: &Path, args: &[&str], target: &Path, policy: Option<&Path>, what: &str) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut command = Command::new(cargo);
    command
        .current_dir(root)
        .args(["build", "-q"])
        .args(args)
        .arg("--target-dir")
        .arg(target);
    match policy {
        Some(policy) => command.env("DTPO_POLICY", policy),
        None => command.env_remove("DTPO_POLICY"),
    };
    let status = command.status().expect("cargo runs");
    assert!(status.success(), "building {what} failed");
}
