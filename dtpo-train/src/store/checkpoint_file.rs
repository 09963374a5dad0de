//! The on-disk envelope of a checkpoint: 8 magic bytes, a little-endian `u16` format version,
//! then the postcard encoding of the checkpoint.
//!
//! postcard is not self-describing, so a checkpoint written by a build with a different
//! `TrainConfig` or trainer state would otherwise fail deep inside decoding with a message
//! that says "corrupt". The envelope turns that into an error that says what happened.

use anyhow::{Result, bail};
use serde::{Serialize, de::DeserializeOwned};
use std::path::Path;

/// Format of the bytes after the header. Bump it whenever a checkpointed type changes shape.
/// (Format 1 was the headerless encoding of the first releases; 2 stored Pendulum states, 3 any
/// plant's in tree runs, 4 any plant's in RPO/PPO runs too.)
pub const FORMAT_VERSION: u16 = 4;

/// The first bytes of every checkpoint this build writes.
pub const MAGIC: &[u8; 8] = b"DTPOCKPT";

/// `MAGIC`, `FORMAT_VERSION`, then `value` in postcard.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend(postcard::to_stdvec(value)?);
    Ok(out)
}

/// Decodes what [`encode`] wrote; `path` only names the file in the errors.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T> {
    let p = path.display();
    let Some(body) = bytes.strip_prefix(MAGIC.as_slice()) else {
        bail!(
            "{p}: not a checkpoint of this format (no header: written by an older dtpo-train, or not a checkpoint); \
             it cannot be resumed by this build, start the run again"
        );
    };
    let Some((version, body)) = body.split_first_chunk::<2>() else {
        bail!("{p}: truncated checkpoint header");
    };
    let version = u16::from_le_bytes(*version);
    if version != FORMAT_VERSION {
        bail!("{p}: checkpoint format {version}, this dtpo-train reads format {FORMAT_VERSION}; start the run again");
    }
    postcard::from_bytes(body).map_err(|e| anyhow::anyhow!("{p}: corrupt checkpoint: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct State {
        iteration: u64,
        params: Vec<f32>,
    }

    #[test]
    fn round_trips_and_names_every_way_it_can_fail() {
        let s = State {
            iteration: 7,
            params: vec![1.5, -0.0, f32::MIN_POSITIVE],
        };
        let bytes = encode(&s).unwrap();
        assert_eq!(&bytes[..8], MAGIC);
        let path = Path::new("run/checkpoint.bin");
        let back: State = decode(&bytes, path).unwrap();
        assert_eq!(back, s);

        let headerless = postcard::to_stdvec(&s).unwrap();
        let e = decode::<State>(&headerless, path).unwrap_err().to_string();
        assert!(
            e.starts_with("run/checkpoint.bin: ") && e.contains("older dtpo-train"),
            "{e}"
        );

        let mut other = bytes.clone();
        other[8] = 9;
        let e = decode::<State>(&other, path).unwrap_err().to_string();
        assert!(
            e.contains("checkpoint format 9") && e.contains(&format!("reads format {FORMAT_VERSION}")),
            "{e}"
        );

        let e = decode::<State>(&bytes[..9], path).unwrap_err().to_string();
        assert!(e.contains("truncated checkpoint header"), "{e}");

        let e = decode::<State>(&bytes[..bytes.len() - 2], path)
            .unwrap_err()
            .to_string();
        assert!(e.contains("corrupt checkpoint"), "{e}");
    }
}
