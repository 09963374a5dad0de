//! `dtpo-codegen tree.json > policy.rs`: the command line over the library.
//!
//! Exit codes: 0 success; 2 for every failure (unreadable file, invalid tree, unusable option,
//! unwritable output), with a one-line message naming the file. With `-o FILE` the output is
//! written to a temporary file beside `FILE` and renamed over it, so that on any error there is
//! no new or partial output file (an existing one is left as it was).
#![forbid(unsafe_code)]

use clap::{Parser, ValueEnum};
use dtpo_codegen::{Code, CodegenError, Emit, Layout, ObsBounds, Options, Precision, generate_file};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum PrecisionArg {
    F32,
    Fixed,
    Both,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum LayoutArg {
    Trained,
    MinExpected,
    MinSize,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum CodeArg {
    Size,
    Speed,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum EmitArg {
    Rust,
    C,
}

/// Compiles a tree.json policy into dependency-free no_std Rust (or a C header) that decides bit
/// for bit as dtpo-core's interpreter.
#[derive(Debug, Parser)]
#[command(name = "dtpo-codegen", version)]
struct Cli {
    /// The tree.json to compile.
    tree: PathBuf,
    /// Write here (atomically) instead of stdout.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    output: Option<PathBuf>,
    /// Name of the main function; the others are NAME_index, NAME_fixed, NAME_index_fixed.
    #[arg(long, value_name = "NAME", default_value = "act")]
    fn_name: String,
    /// Number types of the generated functions [default: f32 for an f32 tree, both for a fixed-point tree].
    #[arg(long, value_enum)]
    precision: Option<PrecisionArg>,
    /// Fraction bits of the fixed-point functions of an f32 tree [default: 16]; a fixed-point tree
    /// keeps its own.
    #[arg(long, value_name = "N")]
    frac_bits: Option<u8>,
    /// Saturate every continuous output to the action bounds at run time (belt and braces: the
    /// leaves of a valid tree already lie within them).
    #[arg(long)]
    clamp: bool,
    /// Output language.
    #[arg(long, value_enum, default_value = "rust")]
    emit: EmitArg,
    /// How the comparisons are arranged: as trained, or rearranged (deciding every input the
    /// same) for the fewest comparisons in all, then per call on average over the observation
    /// box (min-size), or for the fewest per call on average (min-expected).
    #[arg(long, value_enum, default_value = "min-size")]
    layout: LayoutArg,
    /// What the Rust code is shaped for: the least code and constant bytes on a microcontroller
    /// (integer comparisons of the f32 bits, leaf tables), or the fewest instructions per call on
    /// x86-64 (f32 comparisons, leaf constants in the code; with --layout min-expected, the
    /// fastest there).
    #[arg(long, value_enum, default_value = "size")]
    code: CodeArg,
    /// The observation box of min-size and min-expected, LOW:HIGH per observation dimension, comma-separated
    /// [default: the environment's, if dtpo-core knows it and it is finite].
    #[arg(long, value_name = "LOW:HIGH,...", allow_hyphen_values = true)]
    obs_bounds: Option<String>,
    /// Reject fields the format does not define.
    #[arg(long)]
    strict: bool,
}

/// Messages stay on one line even when they quote file data.
fn one_line(message: &str) -> String {
    message
        .chars()
        .flat_map(|c| {
            let escaped: Vec<char> = if c.is_control() {
                c.escape_default().collect()
            } else {
                vec![c]
            };
            escaped
        })
        .collect()
}

fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".dtpo-codegen-")
        .suffix(".tmp")
        .tempfile_in(dir)?;
    tmp.write_all(text.as_bytes())?;
    tmp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    // On failure the temporary file is removed when `tmp` drops.
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

fn run(cli: &Cli) -> Result<(), String> {
    let shown = cli.tree.display().to_string();
    let bytes = std::fs::read(&cli.tree).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let obs_bounds = cli
        .obs_bounds
        .as_deref()
        .map(ObsBounds::parse)
        .transpose()
        .map_err(|error| {
            CodegenError::Option {
                path: Some(shown.clone()),
                error,
            }
            .to_string()
        })?;
    let options = Options {
        fn_name: cli.fn_name.clone(),
        precision: cli.precision.map(|p| match p {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::Fixed => Precision::Fixed,
            PrecisionArg::Both => Precision::Both,
        }),
        frac_bits: cli.frac_bits,
        clamp: cli.clamp,
        emit: match cli.emit {
            EmitArg::Rust => Emit::Rust,
            EmitArg::C => Emit::C,
        },
        layout: match cli.layout {
            LayoutArg::Trained => Layout::Trained,
            LayoutArg::MinExpected => Layout::MinExpected,
            LayoutArg::MinSize => Layout::MinSize,
        },
        code: match cli.code {
            CodeArg::Size => Code::Size,
            CodeArg::Speed => Code::Speed,
        },
        obs_bounds,
        source: None,
        strict: cli.strict,
        output: cli.output.as_ref().map(|p| p.display().to_string()),
    };
    let code = generate_file(&shown, &bytes, &options).map_err(|e| e.to_string())?;
    match &cli.output {
        Some(path) => write_atomically(path, &code).map_err(|e| format!("{}: cannot write: {e}", path.display())),
        None => {
            let mut stdout = std::io::stdout().lock();
            match stdout.write_all(code.as_bytes()).and_then(|()| stdout.flush()) {
                // A closed pipe (`| head`) is the reader's choice, not a failure.
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("stdout: cannot write: {e}")),
                _ => Ok(()),
            }
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("dtpo-codegen: {}", one_line(&message));
            ExitCode::from(2)
        }
    }
}
