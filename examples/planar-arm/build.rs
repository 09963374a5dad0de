//! Compiles the checked-in `tree.json` (the default run of `src/main.rs`) into `policy.rs` in
//! OUT_DIR, which `src/lib.rs` includes: the crate then always holds the code of the tree beside
//! it, and the tests compare the two. With feature `freestanding`, also links the firmware
//! binary freestanding.

#[path = "src/spec.rs"]
#[allow(dead_code)] // build.rs reads the observation box only
mod spec;

use dtpo_codegen::{ObsBounds, Options, generate_file};
use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap());
    let tree = manifest.join("tree.json");
    println!("cargo::rerun-if-changed={}", tree.display());
    println!("cargo::rerun-if-changed=src/spec.rs");
    let bytes = std::fs::read(&tree).unwrap_or_else(|e| panic!("{}: {e}", tree.display()));
    let bounds = spec::OBS_LOW
        .iter()
        .zip(&spec::OBS_HIGH)
        .map(|(l, h)| (*l, *h))
        .collect();
    let options = Options {
        obs_bounds: Some(ObsBounds::new(bounds).expect("spec.rs declares a finite box")),
        ..Options::default()
    };
    let code = generate_file("tree.json", &bytes, &options).unwrap_or_else(|e| panic!("dtpo-codegen: {e}"));
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap()).join("policy.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    // The firmware binary links as every firmware of the project does (dtpo-firmware's helper:
    // freestanding on Linux, cortex-m-rt's link.x on a Cortex-M); the trainer is a host program.
    if std::env::var_os("CARGO_FEATURE_FREESTANDING").is_some() {
        dtpo_firmware::build::link_firmware(Some("planar-arm-firmware"), None);
    }
}
