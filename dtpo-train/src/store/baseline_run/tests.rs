//! An RPO/PPO run on disk, resumed: the same files as an uninterrupted run.

use super::*;
use crate::algo::baselines::plant_tests::{WALK_THRESHOLD, Walk, state_bytes, walk_config, without_wall};
use crate::algo::baselines::{BaselineCheckpoint, BaselineConfig, BaselineTrainer, Normalize};
use std::path::Path;

#[test]
fn discrete_ppo_checkpoints_and_resumes_bit_identically() {
    let mut whole = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    let expected: Vec<_> = std::iter::from_fn(|| whole.step()).map(without_wall).collect();
    assert_eq!(expected.len(), 4);

    let mut first = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    let head: Vec<_> = (0..2).map(|_| without_wall(first.step().unwrap())).collect();
    let bytes = crate::store::checkpoint_file::encode(&first.checkpoint()).unwrap();
    drop(first);
    let cp: BaselineCheckpoint = crate::store::checkpoint_file::decode(&bytes, Path::new("walk")).unwrap();
    assert!(cp.logstd.is_empty() && cp.envs.iter().all(|e| e.normalizers.is_none()));
    let mut resumed = BaselineTrainer::from_checkpoint_with_plant(cp, Walk::boxed()).unwrap();
    assert_eq!(resumed.iteration(), 2);
    let rest: Vec<_> = std::iter::from_fn(|| resumed.step()).map(without_wall).collect();
    assert_eq!([head, rest].concat(), expected);
    assert_eq!(state_bytes(&resumed), state_bytes(&whole));
}

/// `metrics.csv` with the wall-time column zeroed.
fn without_wall_time(csv: &str) -> String {
    csv.lines()
        .enumerate()
        .map(|(i, l)| {
            let mut v: Vec<&str> = l.split(',').collect();
            if i > 0 {
                v[2] = "0";
            }
            v.join(",") + "\n"
        })
        .collect()
}

fn files(dir: &Path) -> (String, String, serde_json::Value) {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    let mut summary: serde_json::Value = serde_json::from_str(&read("summary.json")).unwrap();
    summary["wall_seconds"] = serde_json::Value::Null;
    if let Some(reach) = summary.get_mut("first_reach_target").and_then(|r| r.as_object_mut()) {
        reach.remove("wall_seconds");
    }
    (without_wall_time(&read("metrics.csv")), read("episodes.csv"), summary)
}

#[test]
fn a_discrete_run_on_disk_resumes_to_the_same_files() {
    let (whole, cut) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let trainer = start_with_plant(walk_config(), Walk::boxed(), whole.path()).unwrap();
    // A run killed after writing iteration 3's rows but before its checkpoint: the checkpoint
    // of iteration 2 beside the rows of iteration 3.
    let copy = |names: &[&str]| {
        for name in names {
            std::fs::copy(whole.path().join(name), cut.path().join(name)).unwrap();
        }
    };
    run_to_end(trainer, whole.path(), 5, &mut |t, _| match t.iteration() {
        2 => copy(&[CHECKPOINT, "config.json"]),
        3 => copy(&["metrics.csv", "episodes.csv"]),
        _ => {}
    })
    .unwrap();
    let resumed = resume_with_plant(cut.path(), Walk::boxed()).unwrap();
    assert_eq!(resumed.iteration(), 2);
    let metrics = std::fs::read_to_string(cut.path().join("metrics.csv")).unwrap();
    assert_eq!(
        metrics.lines().count(),
        1 + 2,
        "the rows after the checkpoint are dropped"
    );
    run_to_end(resumed, cut.path(), 5, &mut |_, _| {}).unwrap();
    assert_eq!(files(cut.path()), files(whole.path()));

    let (metrics, _, summary) = files(whole.path());
    assert_eq!(metrics.lines().count(), 1 + 4);
    // No log-std, so no action_std.
    assert!(metrics.lines().skip(1).all(|l| l.ends_with(',')), "{metrics}");
    assert_eq!(summary["algo"], "ppo");
    assert_eq!(summary["env"], "Walk-test");
    assert_eq!(summary["target_return"], WALK_THRESHOLD);
    assert!(summary.get("first_reach_target").is_some() && summary.get("first_reach_minus_200").is_none());
    assert!(summary.get("first_training_ma20_reach_target").is_some());
    assert_eq!(summary["returns"].as_array().unwrap().len(), 5);
}

#[test]
fn the_evaluation_settings_are_recorded_in_config_json_and_older_files_mean_the_defaults() {
    let dir = tempfile::tempdir().unwrap();
    start_with_plant(walk_config(), Walk::boxed(), dir.path()).unwrap();
    assert_eq!(
        crate::store::layout::run_kind(dir.path()),
        Some(crate::store::layout::RunKind::Baseline)
    );
    assert_eq!(recorded_evaluations(dir.path()), Evaluations::default());
    let e = Evaluations {
        eval_interval: 5,
        evaluation_rollouts: 20,
    };
    record_evaluations(dir.path(), e).unwrap();
    assert_eq!(recorded_evaluations(dir.path()), e);
    let config: BaselineConfig =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(CONFIG)).unwrap()).unwrap();
    assert_eq!(config, walk_config());
}

#[test]
fn a_format_4_checkpoint_reads_as_cleanrls_normalization_and_resumes() {
    use crate::store::checkpoint_file::{BEFORE_NORMALIZATION, FORMAT_VERSION, MAGIC, encode};
    let mut t = BaselineTrainer::with_plant(walk_config(), Walk::boxed()).unwrap();
    t.step();
    let cp = t.checkpoint();
    assert_eq!((cp.config.normalize, cp.shared.is_some()), (Normalize::Script, false));
    let body = postcard::to_stdvec(&cp).unwrap();
    // Format 4 is this body without the config's last field (`normalize`, the variant index 0,
    // one byte) and the checkpoint's last (`shared`, `None`, one byte).
    let config_len = postcard::to_stdvec(&cp.config).unwrap().len();
    assert_eq!((body[config_len - 1], body[body.len() - 1]), (0, 0));
    let mut old = MAGIC.to_vec();
    old.extend_from_slice(&BEFORE_NORMALIZATION.to_le_bytes());
    old.extend_from_slice(&body[..config_len - 1]);
    old.extend_from_slice(&body[config_len..body.len() - 1]);
    let path = Path::new("old/rpo-checkpoint.bin");
    let read = decode_checkpoint(&old, path).unwrap();
    assert_eq!(postcard::to_stdvec(&read).unwrap(), body);
    let mut resumed = BaselineTrainer::from_checkpoint_with_plant(read, Walk::boxed()).unwrap();
    assert_eq!(resumed.iteration(), 1);
    let rest: Vec<_> = std::iter::from_fn(|| resumed.step()).map(without_wall).collect();
    let tail: Vec<_> = std::iter::from_fn(|| t.step()).map(without_wall).collect();
    assert_eq!(rest, tail);

    // This build's format reads as it was written, the shared statistics with it.
    let shared = BaselineTrainer::with_plant(
        BaselineConfig {
            normalize: Normalize::Shared,
            ..walk_config()
        },
        Walk::boxed(),
    )
    .unwrap();
    let bytes = encode(&shared.checkpoint()).unwrap();
    assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), FORMAT_VERSION);
    let back = decode_checkpoint(&bytes, path).unwrap();
    assert_eq!(back.shared, shared.checkpoint().shared);
    assert!(back.shared.is_some());
    // A format-4 header on a body of this format is corrupt, not misread.
    let mut mislabelled = bytes.clone();
    mislabelled[8..10].copy_from_slice(&BEFORE_NORMALIZATION.to_le_bytes());
    let e = decode_checkpoint(&mislabelled, path)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("old/rpo-checkpoint.bin: corrupt checkpoint"), "{e}");
}
