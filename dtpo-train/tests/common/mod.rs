//! What the command-line tests share: running the binary, and the shape of a refusal.

use std::process::{Command, Output};

/// Runs the `dtpo-train` binary cargo built for these tests.
pub fn dtpo_train(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dtpo-train"))
        .args(args)
        .output()
        .unwrap()
}

/// The run's standard error, as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Exit code 2, nothing on stdout, one line on stderr containing every one of `needles`; returns
/// that line.
pub fn refused(out: &Output, needles: &[&str]) -> String {
    let message = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{message}");
    assert!(out.stdout.is_empty(), "{}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(message.lines().count(), 1, "{message}");
    for needle in needles {
        assert!(message.contains(needle), "expected {needle:?} in: {message}");
    }
    message
}
