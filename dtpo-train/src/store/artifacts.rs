//! Turning a policy into a `tree.json` document and back, and writing files atomically.

use crate::sim::plant::Plant;
use crate::sim::policy::Policy;
use crate::sim::registry;
use dtpo_core::env::ActionSpace;
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ObsEncoding, ReadOptions, TreeActions, TreeDocument, read_tree_json};
use dtpo_core::tree::OwnedTree;
use serde_json::{Map, Value};
use std::io::Write;
use std::path::Path;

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

/// Copies `from` to `to` through [`write_atomic`] (a reader of `to` sees the old file or the
/// whole copy); the error names the file that failed.
pub fn copy_atomic(from: &Path, to: &Path) -> Result<(), crate::error::Error> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| crate::error::Error::Io { path, source }
    };
    let bytes = std::fs::read(from).map_err(io(from))?;
    write_atomic(to, &bytes).map_err(io(to))
}

/// A tree.json document for `policy`, trained on `plant`.
pub fn document(
    plant: &dyn Plant,
    policy: &Policy,
    encoding: Option<FixedPoint>,
    samples: &[u64],
    training: Map<String, Value>,
) -> TreeDocument {
    let action = match policy {
        Policy::Continuous { low, high, .. } => TreeActions::Continuous {
            low: low.clone(),
            high: high.clone(),
        },
        Policy::Discrete { commands, .. } => TreeActions::Discrete {
            values: commands.clone(),
        },
    };
    let features = plant.features();
    let names: Vec<&str> = features.iter().map(String::as_str).collect();
    let mut doc = TreeDocument::new(&plant.id(), &names, action, policy.tree().clone());
    doc.obs_encoding = encoding.map_or(ObsEncoding::F32, ObsEncoding::Fixed);
    if samples.len() == policy.tree().nodes().len() {
        doc.samples = Some(samples.to_vec());
    }
    doc.training = training;
    doc
}

/// A tree.json read to run it: the policy, the plant it was made for, and the document.
#[derive(Debug)]
pub struct LoadedTree {
    /// The policy.
    pub policy: Policy,
    /// What the tree sees (`None`: raw `f32` observations).
    pub encoding: Option<FixedPoint>,
    /// The plant named by its `env`.
    pub plant: Box<dyn Plant>,
    /// The document as read.
    pub doc: TreeDocument,
}

/// Reads a tree.json for the registered plant its `env` names, with an error naming the file and
/// the node or field.
pub fn read_policy(path: &Path) -> anyhow::Result<LoadedTree> {
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let doc = read_tree_json(&bytes, ReadOptions::default()).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let plant = registry::make(&doc.env).map_err(|e| anyhow::anyhow!("{}: field \"env\": {e}", path.display()))?;
    read_policy_for(path, doc, plant)
}

/// Checks that `doc` was made for `plant` (its `env`, `features` and action space) and builds
/// its policy: a tree is only meaningful on the plant it was trained on, and a tree for another
/// plant that happens to read as many floats would otherwise run on the wrong observations.
pub fn read_policy_for(path: &Path, doc: TreeDocument, plant: Box<dyn Plant>) -> anyhow::Result<LoadedTree> {
    let p = path.display();
    let id = plant.id();
    if doc.env != id {
        anyhow::bail!("{p}: field \"env\": this tree was made for {:?}, not {id:?}", doc.env);
    }
    let features = plant.features();
    if doc.features != features {
        anyhow::bail!(
            "{p}: field \"features\": {id} observes {features:?}, this tree reads {:?}",
            doc.features
        );
    }
    let tree: OwnedTree = doc.tree.clone();
    let dim = plant.action_space().dim();
    let policy = match (&doc.action, plant.action_space()) {
        (TreeActions::Continuous { low, high }, ActionSpace::Box { .. }) if low.len() == dim => Policy::Continuous {
            tree,
            low: low.clone(),
            high: high.clone(),
        },
        (TreeActions::Discrete { values }, ActionSpace::Discrete(n)) if values.len() == n as usize => {
            if let Some(i) = (0..n as usize).find(|&i| values[i] != [i as f32]) {
                anyhow::bail!(
                    "{p}: field \"action\": {id}'s actions are the indices 0..{n}; value {i} is {:?}",
                    values[i]
                );
            }
            Policy::Discrete {
                tree,
                commands: values.clone(),
            }
        }
        (TreeActions::Discrete { values }, ActionSpace::Box { .. }) if values.iter().all(|v| v.len() == dim) => {
            Policy::Discrete {
                tree,
                commands: values.clone(),
            }
        }
        (_, actions) => anyhow::bail!("{p}: field \"action\": does not fit {id}'s action space {actions}"),
    };
    let encoding = match doc.obs_encoding {
        ObsEncoding::F32 => None,
        ObsEncoding::Fixed(fp) => Some(fp),
    };
    Ok(LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    })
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
