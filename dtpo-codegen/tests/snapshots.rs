//! The generated code for small trees, pinned (reviewed by eye; CI=true fails on any change).

mod common;

use common::{generate_data, options};
use dtpo_codegen::{Emit, Layout, ObsBounds, Options, Precision};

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

/// A tree that min-expected re-lays (one leaf then appears twice), with --obs-bounds since
/// dtpo-core does not know the environment; and the same with `--layout trained`.
#[test]
fn relaid() {
    let opts = Options {
        obs_bounds: Some(ObsBounds::parse("-1:3,-1:3").unwrap()),
        ..options(Some(Precision::Both), Emit::Rust)
    };
    insta::assert_snapshot!(generate_data("small-relaid.tree.json", &opts));
    let trained = Options {
        layout: Layout::Trained,
        ..opts.clone()
    };
    insta::assert_snapshot!("relaid_as_trained", generate_data("small-relaid.tree.json", &trained));
    // With recorded samples, a leaf emitted twice says its share is for both places together.
    let counted = generate_data("small-relaid-samples.tree.json", &opts);
    assert_eq!(
        counted
            .matches("node 5, σ 0.25, 18.8% of samples over its 2 places")
            .count(),
        4,
        "{counted}"
    );
    assert!(counted.contains("node 3, σ 0.5, 37.5% of samples\n"), "{counted}");
    // Without bounds: the trained layout, and the header says why.
    let unknown = generate_data("small-relaid.tree.json", &options(None, Emit::Rust));
    assert!(
        unknown.contains("(layout trained: no observation bounds known for Toy-v0, see --obs-bounds)"),
        "{unknown}"
    );
}
