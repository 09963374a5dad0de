//! The host side of the Cortex-M policy checks (`scripts/cortex-m.sh`, `cortex-m/README.md`):
//! what the emulated cores must answer, computed with dtpo-core's interpreter. (The closed loop
//! is the whole firmware's, flown by `dtpo-train fly --qemu`.)
//!
//! ```text
//! cortex_m prepare-checks DIR             the codegen test corpus, the firmware tree: one case directory each
//! cortex_m compare CASE_DIR RUN_DIR LABEL  every output of a run, bit for bit, against the interpreter
//! cortex_m prepare-figures DIR            ours and emlearn's inputs for the reference fixture and the firmware tree
//! cortex_m figures DIR                    the table: bytes, instructions per call, wrong decisions
//! ```
//!
//! A case directory holds the generated `policy.rs` (or, for emlearn, `c-flags` for its C), the
//! `case.rs` that tells the harness (`cortex-m/check.rs`) which functions it has, the inputs
//! (`*.in`: rows of little-endian 32-bit words), and `case.json` (a check's tree and options, for
//! `compare`) or `rustc-flags` (a figure built at another opt-level). The harness writes `*.out`
//! and `*.ticks` into its run directory.

mod cases;
mod figures;
mod words;

use anyhow::{Result, bail};
use std::path::Path;
use std::process::ExitCode;

fn usage() -> &'static str {
    "usage: cortex_m prepare-checks DIR | compare CASE_DIR RUN_DIR LABEL | prepare-figures DIR | figures DIR"
}

fn run(args: &[String]) -> Result<()> {
    let arg = |i: usize| -> Result<&str> {
        match args.get(i) {
            Some(a) => Ok(a.as_str()),
            None => bail!("{}", usage()),
        }
    };
    match arg(0)? {
        "prepare-checks" => cases::prepare_checks(Path::new(arg(1)?)),
        "compare" => cases::compare(Path::new(arg(1)?), Path::new(arg(2)?), arg(3)?),
        "prepare-figures" => figures::prepare(Path::new(arg(1)?)),
        "figures" => figures::report(Path::new(arg(1)?)),
        _ => bail!("{}", usage()),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cortex_m: {e:#}");
            ExitCode::FAILURE
        }
    }
}
