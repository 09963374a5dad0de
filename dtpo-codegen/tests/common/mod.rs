//! Helpers shared by the integration tests.
#![allow(dead_code)]

use dtpo_codegen::{Emit, Options, Precision, generate_file};
use std::path::PathBuf;

/// A file under `tests/data`.
pub fn data(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The reference seed-1 tree from the workspace's test data (`tests/fixtures/trees`).
pub fn fixture() -> (String, Vec<u8>) {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/trees/reference-dtpoc-seed1.tree.json");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ("reference-dtpoc-seed1.tree.json".to_owned(), bytes)
}

/// Options with a precision and language.
pub fn options(precision: Option<Precision>, emit: Emit) -> Options {
    Options {
        precision,
        emit,
        ..Options::default()
    }
}

/// Generates the code for a data file, named by its file name.
pub fn generate_data(name: &str, options: &Options) -> String {
    generate_file(name, &data(name), options).unwrap_or_else(|e| panic!("{e}"))
}
