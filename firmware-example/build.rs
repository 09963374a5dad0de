//! Two jobs: link the freestanding binary (no C start-up files, static, no libc), and pick the
//! policy: `src/policy.rs` (checked in), or the file named by `DTPO_POLICY` (the pipeline's
//! freshly generated one), copied to `OUT_DIR/policy.rs` for `include!`.
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=DTPO_POLICY");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let policy = std::env::var_os("DTPO_POLICY").map_or_else(|| manifest.join("src/policy.rs"), PathBuf::from);
    println!("cargo::rerun-if-changed={}", policy.display());
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("policy.rs");
    if let Err(e) = std::fs::copy(&policy, &out) {
        panic!("{}: cannot read the policy: {e}", policy.display());
    }
    if std::env::var_os("CARGO_FEATURE_FREESTANDING").is_some()
        && std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux")
    {
        for arg in [
            "-nostartfiles",
            "-nostdlib",
            "-static",
            "-Wl,--gc-sections",
            "-Wl,--build-id=none",
        ] {
            println!("cargo::rustc-link-arg-bins={arg}");
        }
    }
}
