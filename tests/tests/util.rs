//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The project's `shared/` folder: `$DTPO_SHARED`, else `../shared` beside the checkout.
pub fn shared_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("DTPO_SHARED") {
        return PathBuf::from(dir);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let candidate = root.join("..").join("shared");
    assert!(
        candidate.join("golden").is_dir(),
        "shared/ not found at {} (set DTPO_SHARED to its path)",
        candidate.display()
    );
    candidate
}

/// A file of the repository's test data, `tests/fixtures/<relative>` (see the READMEs there).
pub fn fixture_path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(relative)
}

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Reads and parses a JSON file, naming it on failure.
pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The next `f32` up (toward +∞).
pub fn next_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        x
    } else if x == 0.0 {
        f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() + 1)
    } else {
        f32::from_bits(x.to_bits() - 1)
    }
}

/// The next `f32` down (toward −∞).
pub fn next_down(x: f32) -> f32 {
    -next_up(-x)
}
