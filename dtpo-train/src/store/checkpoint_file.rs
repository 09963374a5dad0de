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
/// plant's in tree runs, 4 any plant's in RPO/PPO runs too, 5 the RPO/PPO runs' normalization
/// setting and shared statistics, 6 where a refinement's round in flight stands.)
pub const FORMAT_VERSION: u16 = 6;

/// Format 5: the refinement checkpoint had no round in flight (`tools::routes`'s reader
/// upgrades it); every other body is format 6's.
pub const BEFORE_MID_ROUND: u16 = 5;

/// Format 4: the RPO/PPO checkpoint had no normalization setting
/// (`store::baseline_run::decode_checkpoint` upgrades it), and the refinement checkpoint is
/// format 5's; every other body is format 6's.
pub const BEFORE_NORMALIZATION: u16 = 4;

/// Every format [`decode`] reads, newest first.
pub const READS: [u16; 3] = [FORMAT_VERSION, BEFORE_MID_ROUND, BEFORE_NORMALIZATION];

/// The first bytes of every checkpoint this build writes.
pub const MAGIC: &[u8; 8] = b"DTPOCKPT";

/// `MAGIC`, `FORMAT_VERSION`, then `value` in postcard.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend(postcard::to_stdvec(value)?);
    Ok(out)
}

/// Decodes what [`encode`] wrote (or a file of an older format in [`READS`], whose body reads
/// the same for every type but the RPO/PPO and refinement checkpoints, which have their own
/// readers); `path` only names the file in the errors.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T> {
    let (_, body) = split(bytes, path, &READS)?;
    decode_body(body, path)
}

/// The postcard `body` of a checkpoint file (after [`split`]), all of it: bytes left over mean
/// it was not a `T` (say a body of another format's shape), an error like any other corruption.
pub fn decode_body<T: DeserializeOwned>(body: &[u8], path: &Path) -> Result<T> {
    let corrupt = |e: &dyn std::fmt::Display| anyhow::anyhow!("{}: corrupt checkpoint: {e}", path.display());
    let (value, rest) = postcard::take_from_bytes(body).map_err(|e| corrupt(&e))?;
    if !rest.is_empty() {
        return Err(corrupt(&format_args!("{} bytes after the end", rest.len())));
    }
    Ok(value)
}

/// The format version and the body of a checkpoint file, checked to be one of `reads`.
pub fn split<'a>(bytes: &'a [u8], path: &Path, reads: &[u16]) -> Result<(u16, &'a [u8])> {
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
    if !reads.contains(&version) {
        bail!("{p}: checkpoint format {version}, this dtpo-train reads format {FORMAT_VERSION}; start the run again");
    }
    Ok((version, body))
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

        let mut longer = bytes.clone();
        longer.push(0);
        let e = decode::<State>(&longer, path).unwrap_err().to_string();
        assert!(e.contains("corrupt checkpoint: 1 bytes after the end"), "{e}");

        // The older formats read too (their bodies are this one's but for the RPO/PPO and
        // refinement checkpoints, which have their own readers).
        for format in [BEFORE_MID_ROUND, BEFORE_NORMALIZATION] {
            let mut previous = bytes.clone();
            previous[8..10].copy_from_slice(&format.to_le_bytes());
            assert_eq!(decode::<State>(&previous, path).unwrap(), s);
        }
    }
}
