//! A compact binary encoding of a tree for devices: postcard, no allocation needed to decode.
//!
//! Layout (postcard, varint integers, little-endian `f32`): the magic `b"DTPO"`, the blob version
//! (1), the observation dimensions, the [`LeafKind`], the fixed-point format if any, the
//! preorder [`Node`]s and the leaf table. Decoding re-validates the tree, so a corrupted or hostile
//! blob is an error, never an invalid `TreePolicy`.

use crate::fixed::FixedPoint;
use crate::tree::{LeafKind, Node, TreeError, TreePolicy};
use serde::{Deserialize, Serialize};

/// The blob's first four bytes.
pub const MAGIC: [u8; 4] = *b"DTPO";
/// The blob layout version.
pub const VERSION: u8 = 1;

#[derive(Serialize, Deserialize)]
struct Blob<N, P> {
    magic: [u8; 4],
    version: u8,
    obs_dim: u32,
    kind: LeafKind,
    encoding: Option<FixedPoint>,
    nodes: N,
    params: P,
}

/// Why a blob could not be encoded or decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BlobError {
    /// postcard failed (buffer too small, truncated or malformed input, capacity exceeded).
    Postcard(postcard::Error),
    /// Not a dtpo blob, or an unknown version.
    BadHeader,
    /// The decoded tree breaks a rule.
    Tree(TreeError),
}

impl core::fmt::Display for BlobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BlobError::Postcard(e) => write!(f, "blob: {e}"),
            BlobError::BadHeader => f.write_str("blob: not a dtpo tree blob of version 1"),
            BlobError::Tree(e) => write!(f, "blob: {e}"),
        }
    }
}

impl core::error::Error for BlobError {}

impl From<postcard::Error> for BlobError {
    fn from(e: postcard::Error) -> Self {
        BlobError::Postcard(e)
    }
}

/// Encodes `tree` (and its fixed-point format, if it has one) into `buf`, returning the used part.
pub fn encode<'b, N: AsRef<[Node]>, P: AsRef<[f32]>>(
    tree: &TreePolicy<N, P>,
    encoding: Option<FixedPoint>,
    buf: &'b mut [u8],
) -> Result<&'b mut [u8], BlobError> {
    Ok(postcard::to_slice(&header(tree, encoding), buf)?)
}

/// Encodes into a new `Vec`.
#[cfg(feature = "alloc")]
pub fn encode_to_vec<N: AsRef<[Node]>, P: AsRef<[f32]>>(
    tree: &TreePolicy<N, P>,
    encoding: Option<FixedPoint>,
) -> Result<alloc::vec::Vec<u8>, BlobError> {
    Ok(postcard::to_allocvec(&header(tree, encoding))?)
}

fn header<N: AsRef<[Node]>, P: AsRef<[f32]>>(
    tree: &TreePolicy<N, P>,
    encoding: Option<FixedPoint>,
) -> Blob<&[Node], &[f32]> {
    Blob {
        magic: MAGIC,
        version: VERSION,
        obs_dim: tree.obs_dim() as u32,
        kind: tree.kind(),
        encoding,
        nodes: tree.nodes(),
        params: tree.params(),
    }
}

/// A tree decoded into fixed-capacity storage (at most `N` nodes and `P` leaf values).
pub type HeaplessTree<const N: usize, const P: usize> = TreePolicy<heapless::Vec<Node, N>, heapless::Vec<f32, P>>;

/// Decodes a blob into fixed-capacity storage, with no allocator.
pub fn decode<const N: usize, const P: usize>(
    bytes: &[u8],
) -> Result<(HeaplessTree<N, P>, Option<FixedPoint>), BlobError> {
    let blob: Blob<heapless::Vec<Node, N>, heapless::Vec<f32, P>> = postcard::from_bytes(bytes)?;
    finish(blob)
}

/// Decodes a blob into a `Vec`-backed tree.
#[cfg(feature = "alloc")]
pub fn decode_to_owned(bytes: &[u8]) -> Result<(crate::tree::OwnedTree, Option<FixedPoint>), BlobError> {
    let blob: Blob<alloc::vec::Vec<Node>, alloc::vec::Vec<f32>> = postcard::from_bytes(bytes)?;
    finish(blob)
}

fn finish<N: AsRef<[Node]>, P: AsRef<[f32]>>(
    blob: Blob<N, P>,
) -> Result<(TreePolicy<N, P>, Option<FixedPoint>), BlobError> {
    if blob.magic != MAGIC || blob.version != VERSION {
        return Err(BlobError::BadHeader);
    }
    let tree = TreePolicy::new(blob.obs_dim as usize, blob.kind, blob.nodes, blob.params).map_err(BlobError::Tree)?;
    Ok((tree, blob.encoding))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_without_an_allocator() {
        let nodes = [
            Node::Split {
                feature: 1,
                threshold: 0.25,
                left: 1,
                right: 2,
            },
            Node::Leaf { leaf: 0 },
            Node::Leaf { leaf: 1 },
        ];
        let params = [-1.5f32, 0.5, 2.0, 0.25];
        let tree = TreePolicy::new(3, LeafKind::Continuous { dim: 1 }, &nodes[..], &params[..]).unwrap();
        let mut buf = [0u8; 128];
        let used = encode(&tree, FixedPoint::new(16), &mut buf).unwrap().len();
        let (back, enc) = decode::<8, 8>(&buf[..used]).unwrap();
        assert_eq!(enc, FixedPoint::new(16));
        assert_eq!(back.nodes(), tree.nodes());
        assert_eq!(back.params(), tree.params());
        // too small a capacity, truncation and corruption are errors
        assert!(matches!(decode::<2, 8>(&buf[..used]), Err(BlobError::Postcard(_))));
        assert!(decode::<8, 8>(&buf[..used - 1]).is_err());
        let mut bad = buf;
        bad[0] = b'X';
        assert_eq!(decode::<8, 8>(&bad[..used]).map(|_| ()), Err(BlobError::BadHeader));
        assert!(encode(&tree, None, &mut [0u8; 8]).is_err());
    }
}
