//! Errors. Each names the file first, then the node or field (from dtpo-core's `FormatError`) or
//! the option.

use dtpo_core::format::FormatError;
use std::fmt;

/// An option that cannot be used (with this tree).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum OptionError {
    /// `--fn-name` is not a lower-case identifier valid in Rust and C.
    BadFnName(String),
    /// `--frac-bits` above 31.
    BadFracBits(u32),
    /// `--obs-bounds` is not `low:high,…` with finite `low < high`.
    BadObsBounds(String),
    /// `--obs-bounds` has a different number of dimensions than the tree's observations.
    ObsBoundsLength {
        /// The tree's observation dimensions.
        expected: usize,
        /// The bounds given.
        found: usize,
    },
    /// `--frac-bits` differs from the fixed-point tree's own.
    FracBitsConflict {
        /// Asked for.
        requested: u8,
        /// The tree's `obs_encoding.frac_bits`.
        tree: u8,
    },
}

impl fmt::Display for OptionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionError::BadFnName(name) => write!(
                f,
                "--fn-name {name:?}: expected a lower-case identifier ([a-z_][a-z0-9_]*) that is no Rust or C keyword"
            ),
            OptionError::BadFracBits(b) => write!(f, "--frac-bits {b}: expected 0..=31"),
            OptionError::BadObsBounds(text) => write!(
                f,
                "--obs-bounds {text:?}: expected LOW:HIGH per observation dimension, comma-separated, finite, LOW < HIGH"
            ),
            OptionError::ObsBoundsLength { expected, found } => write!(
                f,
                "--obs-bounds: {found} dimensions given, the tree has {expected} observation dimensions"
            ),
            OptionError::FracBitsConflict { requested, tree } => write!(
                f,
                "field \"obs_encoding.frac_bits\": the tree is fixed point with {tree} fraction bits, \
                 --frac-bits {requested} would change what it decides"
            ),
        }
    }
}

impl std::error::Error for OptionError {}

/// Why no code was generated.
#[derive(Clone, Debug, PartialEq)]
pub enum CodegenError {
    /// The file is not a valid `tree.json`.
    Format {
        /// The file as named by the caller.
        path: String,
        /// Where and why, per dtpo-core.
        error: FormatError,
    },
    /// The options do not fit.
    Option {
        /// The file, if known.
        path: Option<String>,
        /// Which option and why.
        error: OptionError,
    },
}

impl fmt::Display for CodegenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CodegenError::Format { path, error } => write!(f, "{path}: {error}"),
            CodegenError::Option {
                path: Some(path),
                error,
            } => write!(f, "{path}: {error}"),
            CodegenError::Option { path: None, error } => write!(f, "{error}"),
        }
    }
}

impl std::error::Error for CodegenError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CodegenError::Format { error, .. } => Some(error),
            CodegenError::Option { error, .. } => Some(error),
        }
    }
}
