//! What to generate.

use crate::error::OptionError;
use sha2::{Digest, Sha256};

/// Which functions to emit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// `act` (and `act_index`) on `f32` observations.
    F32,
    /// `act_fixed` (and `act_index_fixed`) on quantized `i32` observations, integer-only.
    Fixed,
    /// Both.
    Both,
}

impl Precision {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Fixed => "fixed",
            Precision::Both => "both",
        }
    }

    pub(crate) fn has_f32(self) -> bool {
        matches!(self, Precision::F32 | Precision::Both)
    }

    pub(crate) fn has_fixed(self) -> bool {
        matches!(self, Precision::Fixed | Precision::Both)
    }
}

/// The output language.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Emit {
    /// Items of a `no_std` Rust module, for `include!` or `mod`.
    #[default]
    Rust,
    /// A C99 header of `static inline` functions.
    C,
}

impl Emit {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Emit::Rust => "rust",
            Emit::C => "c",
        }
    }
}

/// How the comparisons of a generated function are arranged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Layout {
    /// The trained tree's shape (after dropping the splits that cannot change a decision).
    Trained,
    /// The same comparisons rearranged into the tree with the fewest comparisons per call on
    /// average, on inputs uniform over the observation box (or distributed as the training
    /// samples, when the tree records them); it decides every input as the trained shape does.
    /// Falls back to the trained shape when no observation bounds are known (give
    /// [`Options::obs_bounds`]) or the tree is too large for the search.
    MinExpected,
    /// The same comparisons rearranged into the tree with the fewest comparisons (so the least
    /// code), and of those the one with the fewest comparisons per call on average (the input
    /// model of [`Layout::MinExpected`]); never more comparisons than the trained shape. Same
    /// fallbacks as [`Layout::MinExpected`].
    #[default]
    MinSize,
}

impl Layout {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Trained => "trained",
            Layout::MinExpected => "min-expected",
            Layout::MinSize => "min-size",
        }
    }
}

/// What the Rust code is shaped for (the C header always has the speed shape).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Code {
    /// The least code and constant bytes on a microcontroller: `f32` splits compare the bits of
    /// each feature as integers (no floating-point compare, so no library call on a core without
    /// an FPU), and the integer functions of a continuous tree read their leaf values from
    /// 3-byte table rows instead of building each one in the code.
    #[default]
    Size,
    /// The fewest instructions per call on a core with fast floating point and 32-bit
    /// immediates (x86-64): `f32` splits compare in `f32`, leaf values are constants in the code.
    Speed,
}

impl Code {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Code::Size => "size",
            Code::Speed => "speed",
        }
    }
}

/// `[low, high]` per observation dimension: the observation box of the input model that
/// [`Layout::MinExpected`] optimizes for. Compared by bits.
#[derive(Clone, Debug)]
pub struct ObsBounds(Vec<(f32, f32)>);

impl ObsBounds {
    /// Bounds that are finite with `low < high` in every dimension (at least one).
    pub fn new(bounds: Vec<(f32, f32)>) -> Result<Self, OptionError> {
        let ok = !bounds.is_empty() && bounds.iter().all(|(l, h)| l.is_finite() && h.is_finite() && l < h);
        if ok {
            Ok(ObsBounds(bounds))
        } else {
            let text = bounds
                .iter()
                .map(|(l, h)| format!("{l:?}:{h:?}"))
                .collect::<Vec<_>>()
                .join(",");
            Err(OptionError::BadObsBounds(text))
        }
    }

    /// Parses the command-line form `low:high,low:high,…`.
    pub fn parse(text: &str) -> Result<Self, OptionError> {
        let bad = || OptionError::BadObsBounds(text.to_owned());
        let bounds = text
            .split(',')
            .map(|pair| {
                let (l, h) = pair.split_once(':').ok_or_else(bad)?;
                Ok((
                    l.trim().parse::<f32>().map_err(|_| bad())?,
                    h.trim().parse::<f32>().map_err(|_| bad())?,
                ))
            })
            .collect::<Result<Vec<_>, OptionError>>()?;
        ObsBounds::new(bounds).map_err(|_| bad())
    }

    /// The bounds.
    pub fn as_slice(&self) -> &[(f32, f32)] {
        &self.0
    }

    /// The command-line form, each number the shortest decimal that reads back the same.
    pub fn text(&self) -> String {
        self.0
            .iter()
            .map(|(l, h)| format!("{l:?}:{h:?}"))
            .collect::<Vec<_>>()
            .join(",")
    }
}

impl PartialEq for ObsBounds {
    fn eq(&self, other: &Self) -> bool {
        let bits = |b: &ObsBounds| b.0.iter().map(|(l, h)| (l.to_bits(), h.to_bits())).collect::<Vec<_>>();
        bits(self) == bits(other)
    }
}

impl Eq for ObsBounds {}

/// The file a tree came from, for the generated header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Source {
    /// The path as the user gave it (it is printed, and goes into the regenerate command).
    pub path: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
}

impl Source {
    /// Describes the file `path` with contents `bytes`.
    pub fn new(path: &str, bytes: &[u8]) -> Self {
        let digest = Sha256::digest(bytes);
        let sha256 = digest.iter().map(|b| format!("{b:02x}")).collect();
        Source {
            path: path.to_owned(),
            sha256,
        }
    }
}

/// Code generation options; the command-line flags of the same names.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Options {
    /// Name of the main function (`act`); the others are derived from it (`act_index`,
    /// `act_fixed`, `act_index_fixed`). A lower-case identifier.
    pub fn_name: String,
    /// `None`: `f32` for an `f32` tree, `both` for a fixed-point tree.
    pub precision: Option<Precision>,
    /// Fraction bits of the fixed-point functions of an `f32` tree (default 16). For a
    /// fixed-point tree it must be absent or equal to the tree's.
    pub frac_bits: Option<u8>,
    /// Saturate every continuous output to the action bounds at run time.
    pub clamp: bool,
    /// Output language.
    pub emit: Emit,
    /// How the comparisons are arranged.
    pub layout: Layout,
    /// What the Rust code's shape optimizes.
    pub code: Code,
    /// The observation box for [`Layout::MinExpected`]; `None`: the environment's, when
    /// dtpo-core knows it and its box is finite (every classic-control plant but CartPole-v1).
    pub obs_bounds: Option<ObsBounds>,
    /// The source file, named in the header; `None` for a tree built in memory.
    pub source: Option<Source>,
    /// Recorded in the regenerate command: the tree was read with `--strict`.
    pub strict: bool,
    /// Recorded in the regenerate command: the output file (`-o`), if not stdout.
    pub output: Option<String>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            fn_name: "act".to_owned(),
            precision: None,
            frac_bits: None,
            clamp: false,
            emit: Emit::Rust,
            layout: Layout::MinSize,
            code: Code::Size,
            obs_bounds: None,
            source: None,
            strict: false,
            output: None,
        }
    }
}

/// Rust and C keywords and names a generated function must not take.
const RESERVED: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern", "false", "fn",
    "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "self",
    "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where", "while", "abstract", "become",
    "box", "do", "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "union", "auto",
    "case", "char", "default", "double", "float", "goto", "inline", "int", "long", "register", "restrict", "short",
    "signed", "sizeof", "switch", "typedef", "unsigned", "void", "volatile", "main",
];

/// Whether `name` is usable as a function name in both languages: `[a-z_][a-z0-9_]*`, not `_`, not
/// a keyword, at most 64 characters.
pub(crate) fn valid_fn_name(name: &str) -> bool {
    let mut chars = name.chars();
    let first_ok = chars.next().is_some_and(|c| c.is_ascii_lowercase() || c == '_');
    first_ok
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && name != "_"
        && name.len() <= 64
        && !RESERVED.contains(&name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_known_input() {
        assert_eq!(
            Source::new("x", b"abc").sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn function_names() {
        for ok in ["act", "pendulum_policy", "_p2"] {
            assert!(valid_fn_name(ok), "{ok}");
        }
        for bad in ["", "_", "Act", "2x", "a-b", "fn", "int", "é"] {
            assert!(!valid_fn_name(bad), "{bad}");
        }
    }

    #[test]
    fn obs_bounds_parse_and_print() {
        let b = ObsBounds::parse("-1:1, -1:1,-8.5:8").unwrap();
        assert_eq!(b.as_slice(), &[(-1.0, 1.0), (-1.0, 1.0), (-8.5, 8.0)]);
        assert_eq!(b.text(), "-1.0:1.0,-1.0:1.0,-8.5:8.0");
        assert_eq!(ObsBounds::parse(&b.text()).unwrap(), b);
        for bad in ["", "1", "1:0", "0:0", "0:inf", "nan:1", "0:1,", "a:b", "0:1:2"] {
            assert_eq!(
                ObsBounds::parse(bad),
                Err(OptionError::BadObsBounds(bad.to_owned())),
                "{bad}"
            );
        }
    }
}
