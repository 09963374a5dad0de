//! The generated code for small trees, pinned (reviewed by eye; CI=true fails on any change).

mod common;

use common::{generate_data, options};
use dtpo_codegen::{Code, Emit, Layout, ObsBounds, Options, Precision};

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
/// dtpo-core does not know the environment; and the same with `--layout trained` (which is what
/// the default min-size keeps: re-laying costs a comparison here).
#[test]
fn relaid() {
    let opts = Options {
        obs_bounds: Some(ObsBounds::parse("-1:3,-1:3").unwrap()),
        layout: Layout::MinExpected,
        ..options(Some(Precision::Both), Emit::Rust)
    };
    let min_size = generate_data(
        "small-relaid.tree.json",
        &Options {
            layout: Layout::MinSize,
            ..opts.clone()
        },
    );
    assert!(min_size.contains("(layout trained: already min-size)"), "{min_size}");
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

/// `--code speed`: `f32` comparisons and leaf constants in the code, the header says so.
#[test]
fn speed_shape() {
    let opts = Options {
        code: Code::Speed,
        ..options(Some(Precision::Both), Emit::Rust)
    };
    let code = generate_data("small.tree.json", &opts);
    assert!(code.contains("--code speed"), "{code}");
    assert!(!code.contains("to_bits") && !code.contains("static HIGH"), "{code}");
    assert!(code.contains("_f32 { //"), "{code}");
    let size = generate_data("small.tree.json", &options(Some(Precision::Both), Emit::Rust));
    assert!(size.contains("to_bits") && size.contains("static HIGH"), "{size}");
}
