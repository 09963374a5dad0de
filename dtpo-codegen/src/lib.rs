//! tree.json → no_std Rust.
