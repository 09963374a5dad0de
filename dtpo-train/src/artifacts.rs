//! Turning a policy into a `tree.json` document, and writing files atomically.

use crate::policy::Policy;
use dtpo_core::env::{Env, Pendulum};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ActionSpace, ObsEncoding, ReadOptions, TreeDocument, read_tree_json};
use dtpo_core::tree::OwnedTree;
use serde_json::{Map, Value};
use std::io::Write;
use std::path::Path;

/// The plant these tools train and fly, as tree.json `env`.
pub const ENV_ID: &str = <Pendulum as Env<3, 1>>::ID;

/// Its feature names, as tree.json `features`.
pub const FEATURES: [&str; 3] = <Pendulum as Env<3, 1>>::FEATURES;

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so that a
/// reader (or a crash) never sees a half-written file. On Unix the file is made `rw-r--r--`, as
/// a plain write would leave it under the usual umask (a temporary file starts owner-only).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// A tree.json document for `policy`.
pub fn document(
    policy: &Policy,
    encoding: Option<FixedPoint>,
    samples: &[u64],
    training: Map<String, Value>,
) -> TreeDocument {
    let action = match policy {
        Policy::Continuous { low, high, .. } => ActionSpace::Continuous {
            low: vec![*low],
            high: vec![*high],
        },
        Policy::Discrete { torques, .. } => ActionSpace::Discrete {
            values: torques.iter().map(|t| vec![*t]).collect(),
        },
    };
    let mut doc = TreeDocument::new(ENV_ID, &FEATURES, action, policy.tree().clone());
    doc.obs_encoding = encoding.map_or(ObsEncoding::F32, ObsEncoding::Fixed);
    if samples.len() == policy.tree().nodes().len() {
        doc.samples = Some(samples.to_vec());
    }
    doc.training = training;
    doc
}

/// Reads a tree.json into a policy, with an error naming the file and the node or field.
pub fn read_policy(path: &Path) -> anyhow::Result<(Policy, Option<FixedPoint>, TreeDocument)> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let doc = read_tree_json(&bytes, ReadOptions::default()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    // A tree is only meaningful on the plant it was trained on: a CartPole tree also reads a
    // few floats, and would fly without complaint on the wrong observations.
    if doc.env != ENV_ID {
        anyhow::bail!(
            "{}: field \"env\": this tree was made for {:?}, these tools fly {ENV_ID:?}",
            path.display(),
            doc.env
        );
    }
    if doc.features != FEATURES {
        anyhow::bail!(
            "{}: field \"features\": {ENV_ID} observes {FEATURES:?}, this tree reads {:?}",
            path.display(),
            doc.features
        );
    }
    let tree: OwnedTree = doc.tree.clone();
    let policy = match &doc.action {
        ActionSpace::Continuous { low, high } if low.len() == 1 => Policy::Continuous {
            tree,
            low: low[0],
            high: high[0],
        },
        ActionSpace::Discrete { values } if values.iter().all(|v| v.len() == 1) => Policy::Discrete {
            tree,
            torques: values.iter().map(|v| v[0]).collect(),
        },
        _ => anyhow::bail!(
            "{}: field \"action\": a Pendulum tree has one torque dimension",
            path.display()
        ),
    };
    let encoding = match doc.obs_encoding {
        ObsEncoding::F32 => None,
        ObsEncoding::Fixed(fp) => Some(fp),
    };
    Ok((policy, encoding, doc))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_replace_the_file_and_leave_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tree.json");
        write_atomic(&path, b"first").unwrap();
        write_atomic(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("tree.json")]);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o644, "readable like a plainly written file");
        }
    }

    #[test]
    fn an_atomic_write_into_a_missing_folder_fails_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        assert!(write_atomic(&dir.path().join("missing/tree.json"), b"x").is_err());
    }
}
