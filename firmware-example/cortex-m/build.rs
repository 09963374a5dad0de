//! Links each binary on cortex-m-rt with its board's `memory.x` (one board per target here:
//! `thumbv7em-none-eabihf` is QEMU's mps2-an386, `thumbv6m-none-eabi` its microbit), through
//! dtpo-firmware's build helper, as every firmware of the project links. With feature `measure`,
//! also names the recorded sensor frames the measuring build replays (`DTPO_FRAMES`).
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let target = std::env::var("TARGET").expect("set by cargo");
    println!("cargo::rustc-check-cfg=cfg(board, values(\"mps2-an386\", \"microbit\"))");
    let board = match target.as_str() {
        "thumbv7em-none-eabihf" => Some("mps2-an386"),
        "thumbv6m-none-eabi" => Some("microbit"),
        _ => None,
    };
    if let Some(board) = board {
        println!("cargo::rustc-cfg=board=\"{board}\"");
    }
    let memory = board.map(|b| manifest.join(format!("memory/{b}.x")));
    dtpo_firmware::build::link_firmware(None, memory.as_deref());
    if std::env::var_os("CARGO_FEATURE_MEASURE").is_some() {
        println!("cargo::rerun-if-env-changed=DTPO_FRAMES");
        let frames = std::env::var_os("DTPO_FRAMES")
            .expect("feature measure replays recorded sensor frames: set DTPO_FRAMES (dtpo-train fly --record)");
        let frames = PathBuf::from(frames);
        println!("cargo::rerun-if-changed={}", frames.display());
        let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo")).join("frames.bin");
        std::fs::copy(&frames, &out).unwrap_or_else(|e| panic!("{}: {e}", frames.display()));
    }
}
