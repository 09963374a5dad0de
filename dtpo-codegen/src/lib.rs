//! `tree.json` → dependency-free `no_std` Rust (or a C99 header) that decides bit for bit as
//! dtpo-core's interpreter.
//!
//! # Brief overview
//! - [`generate`] prints a validated [`TreeDocument`]; [`generate_file`] reads the bytes of a
//!   `tree.json` first (with dtpo-core's reader, [`read_tree_json`]) and names the file in every
//!   error. The `dtpo-codegen` binary is a thin CLI over the latter.
//! - [`Options`] are the command-line flags: function name, precision (`f32`, `fixed`, `both`),
//!   fraction bits, `--clamp`, output language, [`Layout`], [`Code`] and [`ObsBounds`].
//! - [`synth`] makes deterministic random trees, for tests and benchmarks.
//!
//! # What the generated Rust looks like
//! Items only (so that `include!` works anywhere), `OBS_DIM`, `ACT_DIM`, `FEATURES`, the action
//! bounds or command table, and `pub fn act(obs: &[f32; OBS_DIM]) -> [f32; ACT_DIM]` as a nested
//! `if`/`else` chain. By default ([`Code::Size`]) the chain compares the bits of each feature as
//! an integer, `if (b1 as i32) <= 0x3dac_9c00 { // sin_theta <= 0.08428192`, after replacing a
//! negative NaN by a positive one: that decides exactly as `x[f] <= t` in `f32` in the
//! interpreter, including at `t`, its neighbours, `±0.0`, NaN (right) and `±∞`, with no
//! floating-point compare (a library call on a core without an FPU). With [`Code::Speed`] it is
//! `if obs[2] <= -0.4312_f32 { // theta_dot`, every threshold the shortest decimal that reads back
//! to the same `f32`. Equal sibling subtrees are merged; the decisions do not change. By default
//! the comparisons are then rearranged into the tree with the fewest comparisons and, of those,
//! the fewest expected per call over the observation box ([`Layout::MinSize`];
//! [`Layout::MinExpected`] drops the first criterion), which decides every input as the trained
//! one does (the argument is in the `layout` module). Discrete trees add `act_index`. With
//! fixed-point precision, `act_fixed(obs: &[i32; OBS_DIM])` is integer-only: it compares
//! `q <= FixedPoint::threshold(t)` (no comparison at all where the threshold lies outside the `i32`
//! range) and returns quantized leaf values, by default read from two function-local tables
//! (`(HIGH[leaf] << 16) | LOW[leaf]`, indexed by the leaf number the chain yields). For a
//! fixed-point tree those are exact; for an `f32` tree compiled with `--precision fixed|both` the
//! leaf means are rounded to the grid, and the decisions are exact for dequantized inputs.
//!
//! The output is a pure function of the tree, the options and the generator version.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod c;
mod chain;
mod error;
mod header;
mod ir;
mod layout;
mod lit;
mod options;
mod plan;
mod rust;
pub mod synth;

pub use error::{CodegenError, OptionError};
pub use header::GENERATOR;
pub use options::{Code, Emit, Layout, ObsBounds, Options, Precision, Source};

use dtpo_core::format::{ReadOptions, TreeDocument, read_tree_json};

/// Generates the code for `doc`. `options.source`, when set, names the file in the header and
/// in errors.
pub fn generate(doc: &TreeDocument, options: &Options) -> Result<String, CodegenError> {
    let plan = plan::Plan::new(doc, options)?;
    Ok(match options.emit {
        Emit::Rust => rust::module(&plan),
        Emit::C => c::header(&plan),
    })
}

/// Reads the `tree.json` bytes of the file `path` and generates its code; `options.source` is
/// filled in from `path` and `bytes`, and `options.strict` selects the reader's strict mode.
/// Every error is prefixed with `path`.
pub fn generate_file(path: &str, bytes: &[u8], options: &Options) -> Result<String, CodegenError> {
    let read = ReadOptions { strict: options.strict };
    let doc = read_tree_json(bytes, read).map_err(|error| CodegenError::Format {
        path: path.to_owned(),
        error,
    })?;
    let options = Options {
        source: Some(Source::new(path, bytes)),
        ..options.clone()
    };
    generate(&doc, &options)
}
