//! For a firmware crate's `build.rs` (feature `build`; add this crate as a build-dependency with
//! it): the linker setup of its binaries, which depends only on the target, and the choice of its
//! generated policy file. Every firmware of the project (firmware-example's three targets, the
//! planar arm's) links through here, so the flags live once.
//!
//! - x86-64 Linux, freestanding: no C start-up files, no libc, static
//!   (`-nostartfiles -nostdlib -static`), unused sections dropped.
//! - A bare-metal target (`target_os = "none"`, the Cortex-M ones): `cortex-m-rt`'s `link.x`
//!   (vector table, reset, sections), which includes the board's `memory.x`: the file given here
//!   is copied to `OUT_DIR` and that folder put on the linker's search path. `-nostartfiles`
//!   because the linker is `arm-none-eabi-gcc` (the Debian compiler has no `rust-lld`), whose
//!   own start-up files would otherwise be linked in.

use std::path::{Path, PathBuf};

/// What a firmware binary runs on, from cargo's `CARGO_CFG_TARGET_*` of the build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Platform {
    /// x86-64 (or any) Linux: the freestanding runtime.
    Linux,
    /// No operating system: a microcontroller on `cortex-m-rt`.
    BareMetal,
    /// Anything else: no firmware binary is linked there.
    Other,
}

/// The platform cargo is building for.
pub fn platform() -> Platform {
    match std::env::var("CARGO_CFG_TARGET_OS").as_deref() {
        Ok("linux") => Platform::Linux,
        Ok("none") => Platform::BareMetal,
        _ => Platform::Other,
    }
}

/// Prints the link arguments of the firmware binaries: all of the package's binaries when `bin`
/// is `None`, else only that one (a package whose other binaries are ordinary host programs).
/// `memory_x` is the board's memory layout, needed on a bare-metal target only.
///
/// # Panics
/// When `OUT_DIR` is unset (not run by cargo) or `memory_x` cannot be copied there.
pub fn link_firmware(bin: Option<&str>, memory_x: Option<&Path>) {
    let args: &[&str] = match platform() {
        Platform::Linux => &[
            "-nostartfiles",
            "-nostdlib",
            "-static",
            "-Wl,--gc-sections",
            "-Wl,--build-id=none",
        ],
        Platform::BareMetal => {
            if let Some(memory) = memory_x {
                let out = out_dir();
                println!("cargo::rerun-if-changed={}", memory.display());
                std::fs::copy(memory, out.join("memory.x"))
                    .unwrap_or_else(|e| panic!("{}: cannot copy the memory layout: {e}", memory.display()));
                println!("cargo::rustc-link-search={}", out.display());
            }
            &["-nostartfiles", "-nostdlib", "-Tlink.x", "-Wl,--gc-sections"]
        }
        Platform::Other => &[],
    };
    for arg in args {
        match bin {
            None => println!("cargo::rustc-link-arg-bins={arg}"),
            Some(name) => println!("cargo::rustc-link-arg-bin={name}={arg}"),
        }
    }
}

/// Copies the generated policy to `OUT_DIR/<name>` for `include!`: `default` (the checked-in
/// file), or the file named by environment variable `var` when set (a pipeline's fresh one).
///
/// # Panics
/// When the file cannot be read, naming it.
pub fn policy_file(var: &str, default: &Path, name: &str) {
    println!("cargo::rerun-if-env-changed={var}");
    let policy = std::env::var_os(var).map_or_else(|| default.to_path_buf(), PathBuf::from);
    println!("cargo::rerun-if-changed={}", policy.display());
    let out = out_dir().join(name);
    if let Err(e) = std::fs::copy(&policy, &out) {
        panic!("{}: cannot read the policy: {e}", policy.display());
    }
}

fn out_dir() -> PathBuf {
    PathBuf::from(std::env::var_os("OUT_DIR").expect("set by cargo"))
}
