//! The refinement stage's checkpoint, [`REFINE_CHECKPOINT`] in a route's directory: the search's
//! settings and the tree it started from (so that a checkpoint of another search is refused, not
//! resumed), and where the search stands ([`SearchState`]).
//!
//! Format 6 of the [envelope](crate::store::checkpoint_file) added where the round in flight
//! stands ([`SearchState::round`]): formats 4 and 5 were written between two rounds only, and
//! read as such.

use super::Search;
use crate::algo::refine::SearchState;
use crate::store::artifacts::write_atomic;
use crate::store::checkpoint_file::{BEFORE_MID_ROUND, BEFORE_NORMALIZATION, READS, decode_body, encode, split};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The file's name in a route's directory.
pub const REFINE_CHECKPOINT: &str = "refine-checkpoint.bin";

/// What [`REFINE_CHECKPOINT`] holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RefineCheckpoint {
    /// The search's settings.
    pub search: Search,
    /// The nodes of the tree it refines.
    pub source_nodes: Vec<dtpo_core::tree::Node>,
    /// Its leaf parameters.
    pub source_params: Vec<f32>,
    /// Where it stands.
    pub state: SearchState,
}

/// The checkpoint at `path`, or `None` when there is none.
pub(crate) fn read(path: &Path) -> Result<Option<RefineCheckpoint>> {
    match std::fs::read(path) {
        Ok(bytes) => decode(&bytes, path).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("{}", path.display())),
    }
}

/// A checkpoint file's bytes (`path` only names it in the errors): this build's format, or an
/// older one taken between two rounds.
pub(crate) fn decode(bytes: &[u8], path: &Path) -> Result<RefineCheckpoint> {
    match split(bytes, path, &READS)? {
        (BEFORE_MID_ROUND | BEFORE_NORMALIZATION, body) => {
            decode_body::<legacy::RefineCheckpointV5>(body, path).map(Into::into)
        }
        (_, body) => decode_body(body, path),
    }
}

/// Writes `checkpoint` to `path` atomically (a reader sees the old file or the new one).
pub(crate) fn write(path: &Path, checkpoint: &RefineCheckpoint) -> Result<()> {
    let bytes = encode(checkpoint)?;
    write_atomic(path, &bytes).with_context(|| format!("{}", path.display()))
}

/// The shapes of formats 4 and 5.
mod legacy {
    use super::{RefineCheckpoint, Search, SearchState};
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub struct SearchStateV5 {
        nodes: Vec<dtpo_core::tree::Node>,
        params: Vec<f32>,
        before: f64,
        best: f64,
        rounds_done: usize,
        threshold_moves: usize,
        leaf_moves: usize,
        evaluations: usize,
        finished: bool,
    }

    #[derive(Deserialize)]
    pub struct RefineCheckpointV5 {
        search: Search,
        source_nodes: Vec<dtpo_core::tree::Node>,
        source_params: Vec<f32>,
        state: SearchStateV5,
    }

    impl From<RefineCheckpointV5> for RefineCheckpoint {
        fn from(c: RefineCheckpointV5) -> Self {
            let s = c.state;
            RefineCheckpoint {
                search: c.search,
                source_nodes: c.source_nodes,
                source_params: c.source_params,
                state: SearchState {
                    nodes: s.nodes,
                    params: s.params,
                    before: s.before,
                    best: s.best,
                    rounds_done: s.rounds_done,
                    threshold_moves: s.threshold_moves,
                    leaf_moves: s.leaf_moves,
                    evaluations: s.evaluations,
                    finished: s.finished,
                    round: None,
                },
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::refine::RoundCursor;
    use crate::store::checkpoint_file::{FORMAT_VERSION, MAGIC};
    use dtpo_core::tree::Node;

    fn checkpoint(round: Option<RoundCursor>) -> RefineCheckpoint {
        let nodes = vec![
            Node::Split {
                feature: 1,
                threshold: 0.25,
                left: 1,
                right: 2,
            },
            Node::Leaf { leaf: 0 },
            Node::Leaf { leaf: 1 },
        ];
        RefineCheckpoint {
            search: Search {
                episodes: 200,
                seed: 3,
                rounds: 4,
                budget: 2000,
            },
            source_nodes: nodes.clone(),
            source_params: vec![0.1, 0.9, 0.7, 0.3],
            state: SearchState {
                nodes,
                params: vec![0.9, 0.1, 0.7, 0.3],
                before: 120.5,
                best: 131.25,
                rounds_done: 1,
                threshold_moves: 4,
                leaf_moves: 1,
                evaluations: 517,
                finished: false,
                round,
            },
        }
    }

    #[test]
    fn a_mid_round_checkpoint_round_trips_and_an_older_one_reads_as_taken_between_rounds() {
        let path = Path::new("run/refine-checkpoint.bin");
        let mid = checkpoint(Some(RoundCursor {
            nodes: checkpoint(None).source_nodes,
            params: vec![0.1, 0.9, 0.7, 0.3],
            coordinates_done: 2,
            improved: true,
        }));
        let bytes = encode(&mid).unwrap();
        assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), FORMAT_VERSION);
        assert_eq!(decode(&bytes, path).unwrap(), mid);

        // Formats 4 and 5 are this body without the state's last field (`round`: `None`, one
        // zero byte, since a checkpoint then was only written between two rounds).
        let between = checkpoint(None);
        let body = postcard::to_stdvec(&between).unwrap();
        assert_eq!(body.last(), Some(&0));
        for format in [BEFORE_MID_ROUND, BEFORE_NORMALIZATION] {
            let mut old = MAGIC.to_vec();
            old.extend_from_slice(&format.to_le_bytes());
            old.extend_from_slice(&body[..body.len() - 1]);
            assert_eq!(decode(&old, path).unwrap(), between, "format {format}");
            // A body of this format under an older header is corrupt, not misread.
            let mut mislabelled = encode(&mid).unwrap();
            mislabelled[8..10].copy_from_slice(&format.to_le_bytes());
            let e = decode(&mislabelled, path).unwrap_err().to_string();
            assert!(e.contains("run/refine-checkpoint.bin: corrupt checkpoint"), "{e}");
        }
    }

    #[test]
    fn a_missing_checkpoint_is_none_and_a_written_one_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(REFINE_CHECKPOINT);
        assert_eq!(read(&path).unwrap(), None);
        let c = checkpoint(None);
        write(&path, &c).unwrap();
        assert_eq!(read(&path).unwrap(), Some(c));
    }
}
