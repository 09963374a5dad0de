//! Three jobs: pick the Pendulum policy (`src/policy.rs`, checked in, or the file named by
//! `DTPO_POLICY`, the pipeline's freshly generated one, copied to `OUT_DIR/policy.rs` for
//! `include!`), compile the CartPole tree (`cartpole/tree.json`, by dtpo-codegen, to
//! `OUT_DIR/cartpole_policy.rs`), and link the freestanding binary (no C start-up files, static,
//! no libc). The first and the last are dtpo-firmware's build helpers.
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    dtpo_firmware::build::policy_file("DTPO_POLICY", &manifest.join("src/policy.rs"), "policy.rs");
    let tree = manifest.join("cartpole/tree.json");
    println!("cargo::rerun-if-changed={}", tree.display());
    let bytes = std::fs::read(&tree).unwrap_or_else(|e| panic!("{}: {e}", tree.display()));
    let code = dtpo_codegen::generate_file("cartpole/tree.json", &bytes, &dtpo_codegen::Options::default())
        .unwrap_or_else(|e| panic!("dtpo-codegen: {e}"));
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("cartpole_policy.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    if std::env::var_os("CARGO_FEATURE_FREESTANDING").is_some() {
        dtpo_firmware::build::link_firmware(None, None);
    }
}
