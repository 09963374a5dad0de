//! `summary.json`: what a finished run reports, one shape for both kinds of run. A tree run
//! ([`crate::store::run`]) and an RPO/PPO run ([`crate::store::baseline_run`]) write a
//! [`RunSummary`]; sweeps test for the file and `dtpo-train report` reads it back with serde.
//!
//! The first reach has one key whatever the plant, `first_reach_target` (its `target_return`
//! says which return was reached); files written before it, where Pendulum-v1's key was
//! `first_reach_minus_200`, still read.

use crate::store::artifacts::write_atomic;
use anyhow::{Context, Result};
use serde::{Deserialize, Deserializer, Serialize};
use std::path::Path;

/// The file's name inside a run directory; written when a run is complete.
pub const SUMMARY: &str = "summary.json";

/// The first in-training evaluation at or above the plant's target return.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reach {
    /// Environment steps when it was reached.
    pub timesteps: u64,
    /// Wall seconds into the run.
    #[serde(deserialize_with = "f64_or_null")]
    pub wall_seconds: f64,
    /// The target (−200 for Pendulum-v1, gymnasium's solve threshold elsewhere); older files
    /// may lack it.
    #[serde(default)]
    pub target_return: Option<f64>,
}

/// What a finished run reports, as summary.json holds it. JSON has no NaN: a non-finite
/// number is written as `null` and reads back as NaN.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// `dtpo-c`, `dtpo`, `rpo` or `ppo`.
    pub algo: String,
    /// The run's seed.
    pub seed: u64,
    /// The plant's id.
    pub env: String,
    /// Episodes of the final evaluation (on `rollout::final_start_states`).
    pub episodes: usize,
    /// Their mean return.
    #[serde(deserialize_with = "f64_or_null")]
    pub mean_return: f64,
    /// Its standard error.
    #[serde(deserialize_with = "f64_or_null")]
    pub sem_return: f64,
    /// A tree run's mean return before the leaf polish (equal to `mean_return` without one);
    /// `None` for the baselines.
    #[serde(default)]
    pub unpolished_mean_return: Option<f64>,
    /// The final evaluation's returns, episode by episode.
    #[serde(deserialize_with = "f64s_or_nulls")]
    pub returns: Vec<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Environment steps.
    pub timesteps: u64,
    /// Wall seconds of training.
    #[serde(deserialize_with = "f64_or_null")]
    pub wall_seconds: f64,
    /// The plant's target return, if it has one.
    #[serde(default)]
    pub target_return: Option<f64>,
    /// The first in-training evaluation at or above the target.
    #[serde(default, alias = "first_reach_minus_200")]
    pub first_reach_target: Option<Reach>,
    /// RPO/PPO: the step at which the 20-episode moving average of training returns first
    /// reached the target (`None` for trees).
    #[serde(
        default,
        alias = "first_training_ma20_reach_minus_200",
        rename = "first_training_ma20_reach_target"
    )]
    pub first_training_ma20_reach: Option<u64>,
    /// A tree's leaves (`None` for the baselines).
    pub leaves: Option<usize>,
    /// A discrete tree's number of commands (`None` otherwise).
    pub num_discrete_actions: Option<usize>,
}

fn f64_or_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn f64s_or_nulls<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect())
}

impl RunSummary {
    /// Writes `dir/summary.json` atomically (pretty JSON, a newline at the end).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(SUMMARY);
        write_atomic(&path, (serde_json::to_string_pretty(self)? + "\n").as_bytes())
            .with_context(|| path.display().to_string())
    }

    /// Reads a summary.json's text.
    pub fn parse(text: &str) -> Result<RunSummary> {
        Ok(serde_json::from_str(text)?)
    }

    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<RunSummary> {
        Self::read_file(&dir.join(SUMMARY))
    }

    /// Reads the summary in the file `path` (e.g. a route's kept `summary-trained.json`).
    pub fn read_file(path: &Path) -> Result<RunSummary> {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        Self::parse(&text).with_context(|| format!("{}: not a summary", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> RunSummary {
        RunSummary {
            algo: "dtpo-c".into(),
            seed: 3,
            env: "Pendulum-v1".into(),
            episodes: 2,
            mean_return: -150.5,
            sem_return: f64::NAN,
            unpolished_mean_return: Some(-151.0),
            returns: vec![-150.0, -151.0],
            iterations: 7,
            timesteps: 70_000,
            wall_seconds: 1.25,
            target_return: Some(-200.0),
            first_reach_target: Some(Reach {
                timesteps: 40_000,
                wall_seconds: 0.5,
                target_return: Some(-200.0),
            }),
            first_training_ma20_reach: None,
            leaves: Some(16),
            num_discrete_actions: None,
        }
    }

    #[test]
    fn what_is_written_reads_back_and_nan_becomes_null() {
        let dir = tempfile::tempdir().unwrap();
        let s = example();
        s.write(dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(SUMMARY)).unwrap();
        assert!(text.contains("\"sem_return\": null"), "{text}");
        assert!(text.contains("\"first_reach_target\": {"), "{text}");
        let back = RunSummary::read(dir.path()).unwrap();
        assert!(back.sem_return.is_nan());
        assert_eq!(
            RunSummary {
                sem_return: 0.0,
                ..back
            },
            RunSummary { sem_return: 0.0, ..s }
        );
    }

    #[test]
    fn files_with_pendulums_old_keys_still_read() {
        let old = r#"{"algo": "rpo", "seed": 1, "env": "Pendulum-v1", "episodes": 1, "mean_return": -180.0,
            "sem_return": 0.0, "returns": [-180.0], "iterations": 2, "timesteps": 4096, "wall_seconds": 3.0,
            "first_reach_minus_200": {"timesteps": 2048, "wall_seconds": 1.5},
            "first_training_ma20_reach_minus_200": 4096, "leaves": null, "num_discrete_actions": null}"#;
        let s = RunSummary::parse(old).unwrap();
        assert_eq!(s.first_reach_target.map(|r| r.timesteps), Some(2048));
        assert_eq!(s.first_reach_target.and_then(|r| r.target_return), None);
        assert_eq!(s.first_training_ma20_reach, Some(4096));
        assert_eq!((s.target_return, s.unpolished_mean_return), (None, None));
    }
}
