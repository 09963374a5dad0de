//! The library's typed errors. A configuration error names the field, not a command-line flag:
//! the command line maps fields to its flags.

use std::path::PathBuf;

/// What went wrong, and with which configuration field, plant, checkpoint, policy, bridge or file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration field holds a value the trainer cannot use. `reason` may name other
    /// fields, each in backticks.
    #[error("{field} {reason}")]
    Config {
        /// The field, as `TrainConfig` or `BaselineConfig` spells it.
        field: &'static str,
        /// Why, starting with a verb ("must be at least 2").
        reason: String,
    },
    /// A plant that is not registered, cannot start, or does not suit the configuration.
    #[error("{0}")]
    Plant(String),
    /// A checkpoint that does not decode or does not fit its configuration or plant.
    #[error("{0}")]
    Checkpoint(String),
    /// A policy that does not suit what is asked of it (e.g. polishing a discrete tree).
    #[error("{0}")]
    Policy(String),
    /// The gymnasium bridge failed.
    #[error("gymnasium bridge: {0}")]
    Bridge(String),
    /// A tree file that cannot be read or used.
    #[error("{}: {reason}", path.display())]
    Tree {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error of the operating system.
        source: std::io::Error,
    },
}

impl Error {
    /// A [`Error::Config`] for `field`.
    pub fn config(field: &'static str, reason: impl Into<String>) -> Self {
        Error::Config {
            field,
            reason: reason.into(),
        }
    }

    /// The message with every configuration field (the one in error and those in backticks in
    /// its reason) spelled by `name`, e.g. as the command line's flag.
    pub fn with_field_names(&self, name: impl Fn(&str) -> String) -> String {
        match self {
            Error::Config { field, reason } => {
                let mut out = format!("{} ", name(field));
                let mut parts = reason.split('`');
                out.push_str(parts.next().unwrap_or_default());
                while let (Some(inner), rest) = (parts.next(), parts.next()) {
                    out.push_str(&name(inner));
                    out.push_str(rest.unwrap_or_default());
                }
                out
            }
            other => other.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_error_names_its_fields_and_can_spell_them_as_flags() {
        let e = Error::config("simulation_steps", "must be a multiple of `num_envs`");
        assert_eq!(e.to_string(), "simulation_steps must be a multiple of `num_envs`");
        let flag = |f: &str| format!("--{}", f.replace('_', "-"));
        assert_eq!(
            e.with_field_names(flag),
            "--simulation-steps must be a multiple of --num-envs"
        );
    }
}
