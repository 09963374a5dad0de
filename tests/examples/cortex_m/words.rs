//! The files the harness reads and writes: little-endian 32-bit words, one row after another.

use anyhow::{Context, Result, bail};
use std::path::Path;

pub fn write(path: &Path, words: &[u32]) -> Result<()> {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    std::fs::write(path, bytes).with_context(|| format!("{}: cannot write", path.display()))
}

pub fn read(path: &Path) -> Result<Vec<u32>> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    if !bytes.len().is_multiple_of(4) {
        bail!("{}: {} bytes, not whole 32-bit words", path.display(), bytes.len());
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// `words` cut into rows of `width`, checking that they divide evenly.
pub fn rows<'a>(path: &Path, words: &'a [u32], width: usize) -> Result<std::slice::ChunksExact<'a, u32>> {
    if width == 0 || !words.len().is_multiple_of(width) {
        bail!("{}: {} words do not make rows of {width}", path.display(), words.len());
    }
    Ok(words.chunks_exact(width))
}

pub fn f32s(row: &[u32]) -> Vec<f32> {
    row.iter().map(|w| f32::from_bits(*w)).collect()
}

pub fn i32s(row: &[u32]) -> Vec<i32> {
    row.iter().map(|w| *w as i32).collect()
}
