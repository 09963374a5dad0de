//! The generated code for small trees, pinned (reviewed by eye; CI=true fails on any change).

mod common;

use common::{generate_data, options};
use dtpo_codegen::{Emit, Options, Precision};

#[test]
fn continuous_f32() {
    insta::assert_snapshot!(generate_data("small.tree.json", &options(None, Emit::Rust)));
}

#[test]
fn continuous_both_clamped_renamed() {
    let opts = Options {
        fn_name: "pendulum_policy".to_owned(),
        clamp: true,
        frac_bits: Some(12),
        ..options(Some(Precision::Both), Emit::Rust)
    };
    insta::assert_snapshot!(generate_data("small.tree.json", &opts));
}

#[test]
fn fixed_tree() {
    insta::assert_snapshot!(generate_data("small-fixed.tree.json", &options(None, Emit::Rust)));
}

#[test]
fn discrete() {
    insta::assert_snapshot!(generate_data(
        "small-discrete.tree.json",
        &options(Some(Precision::Both), Emit::Rust)
    ));
}

#[test]
fn c_header() {
    let opts = Options {
        clamp: true,
        ..options(Some(Precision::Both), Emit::C)
    };
    insta::assert_snapshot!(generate_data("small.tree.json", &opts));
}

#[test]
fn c_header_discrete() {
    insta::assert_snapshot!(generate_data(
        "small-discrete.tree.json",
        &options(Some(Precision::Both), Emit::C)
    ));
}

#[test]
fn output_is_deterministic() {
    let opts = options(Some(Precision::Both), Emit::Rust);
    assert_eq!(
        generate_data("small.tree.json", &opts),
        generate_data("small.tree.json", &opts)
    );
}
