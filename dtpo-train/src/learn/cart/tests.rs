use super::*;

use proptest::prelude::*;
use serde::Deserialize;

fn params() -> CartParams {
    CartParams::default()
}

fn fit(x: &[f32], nf: usize, y: &[f64], no: usize, p: &CartParams) -> RegressionTree {
    fit_regression_tree(x, nf, y, no, p).unwrap()
}

fn split_of(node: &CartNode) -> (usize, f64, usize, usize) {
    match node {
        CartNode::Split {
            feature,
            threshold_f64,
            left,
            right,
            ..
        } => (*feature, *threshold_f64, *left, *right),
        CartNode::Leaf { .. } => panic!("expected a split, got {node:?}"),
    }
}

fn leaf_value(node: &CartNode) -> &[f64] {
    match node {
        CartNode::Leaf { value, .. } => value,
        CartNode::Split { .. } => panic!("expected a leaf, got {node:?}"),
    }
}

// ---------------------------------------------------------------- hand-computed cases

#[test]
fn four_points_one_split() {
    let x = [1.0f32, 2.0, 3.0, 4.0];
    let y = [1.0, 1.0, 5.0, 5.0];
    let t = fit(&x, 1, &y, 1, &params());
    assert_eq!(t.nodes.len(), 3);
    let (f, thr, l, r) = split_of(&t.nodes[0]);
    assert_eq!((f, thr, l, r), (0, 2.5, 1, 2));
    assert_eq!(t.nodes[0].impurity(), 4.0);
    assert_eq!(t.nodes[0].n_samples(), 4);
    assert_eq!(leaf_value(&t.nodes[1]), &[1.0]);
    assert_eq!(leaf_value(&t.nodes[2]), &[5.0]);
    assert_eq!(t.nodes[1].impurity(), 0.0);
    assert_eq!(t.nodes[2].n_samples(), 2);
    assert_eq!(t.predict(&[2.5]), &[1.0]);
    assert_eq!(t.predict(&[2.5000002]), &[5.0]);
    assert_eq!(t.predict(&[f32::NAN]), &[5.0]);
    assert_eq!((t.n_leaves(), t.depth()), (2, 1));
}

#[test]
fn six_points_two_features_two_outputs() {
    // Output 0 is a step in x0 at 2.5; output 1 is constant; x1 interleaves the groups.
    let x = [
        0.0f32, 5.0, //
        1.0, 3.0, //
        2.0, 1.0, //
        3.0, 0.0, //
        4.0, 2.0, //
        5.0, 4.0,
    ];
    let y = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 10.0, 1.0, 10.0, 1.0, 10.0, 1.0];
    for rs in 0..8 {
        let p = CartParams {
            random_state: rs,
            ..params()
        };
        let t = fit(&x, 2, &y, 2, &p);
        assert_eq!(t.nodes.len(), 3);
        assert_eq!(split_of(&t.nodes[0]), (0, 2.5, 1, 2));
        // (var(y0) + var(y1)) / 2 = (25 + 0) / 2.
        assert_eq!(t.nodes[0].impurity(), 12.5);
        assert_eq!(leaf_value(&t.nodes[1]), &[0.0, 1.0]);
        assert_eq!(leaf_value(&t.nodes[2]), &[10.0, 1.0]);
        assert_eq!(t.predict(&[2.0, 100.0]), &[0.0, 1.0]);
    }
}

#[test]
fn constant_and_near_constant_features_are_never_split() {
    let one = 1.0f32;
    // Feature 0 is constant, feature 1 varies by single ulps around 1.0 (within
    // FEATURE_THRESHOLD of each other, so constant for sklearn), feature 2 is informative.
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..8 {
        x.extend([7.0f32, f32::from_bits(one.to_bits() + i % 3), i as f32]);
        y.push(if i < 3 { -1.0 } else { 2.0 });
    }
    for rs in 0..6 {
        let p = CartParams {
            random_state: rs,
            ..params()
        };
        let t = fit(&x, 3, &y, 1, &p);
        assert_eq!(t.nodes.len(), 3, "{t:?}");
        assert_eq!(split_of(&t.nodes[0]), (2, 2.5, 1, 2));
        assert_eq!(leaf_value(&t.nodes[1]), &[-1.0]);
        assert_eq!(leaf_value(&t.nodes[2]), &[2.0]);
    }
}

#[test]
fn all_equal_y_is_a_single_leaf() {
    let x = [3.0f32, 1.0, 2.0, 5.0, 4.0];
    let y = [0.25, 0.25, 0.25, 0.25, 0.25];
    let t = fit(&x, 1, &y, 1, &params());
    assert_eq!(t.nodes.len(), 1);
    assert_eq!(leaf_value(&t.nodes[0]), &[0.25]);
    assert_eq!(t.nodes[0].impurity(), 0.0);
    assert_eq!(t.nodes[0].n_samples(), 5);
    assert_eq!(t.apply(&[100.0]), 0);
    // Also best-first.
    let p = CartParams {
        max_leaf_nodes: Some(4),
        ..params()
    };
    assert_eq!(fit(&x, 1, &y, 1, &p).nodes.len(), 1);
}

#[test]
fn single_sample() {
    let t = fit(&[1.0, 2.0], 2, &[3.0, 4.0], 2, &params());
    assert_eq!(t.nodes.len(), 1);
    assert_eq!(leaf_value(&t.nodes[0]), &[3.0, 4.0]);
}

/// y = [0,0,1,1,10,10,20,20] on x = 1..8: the root splits at 4.5; the right child (improvement
/// 12.5) is better than the left (0.125).
fn staircase() -> (Vec<f32>, Vec<f64>) {
    let x = (1..=8).map(|i| i as f32).collect();
    let y = vec![0.0, 0.0, 1.0, 1.0, 10.0, 10.0, 20.0, 20.0];
    (x, y)
}

#[test]
fn depth_first_node_order() {
    let (x, y) = staircase();
    let t = fit(&x, 1, &y, 1, &params());
    // 0: root; 1: left, 2-3: its children; 4: right, 5-6: its children.
    assert_eq!(t.nodes.len(), 7);
    assert_eq!(split_of(&t.nodes[0]), (0, 4.5, 1, 4));
    assert_eq!(split_of(&t.nodes[1]), (0, 2.5, 2, 3));
    assert_eq!(split_of(&t.nodes[4]), (0, 6.5, 5, 6));
    let values: Vec<f64> = [2, 3, 5, 6].iter().map(|&i| leaf_value(&t.nodes[i])[0]).collect();
    assert_eq!(values, [0.0, 1.0, 10.0, 20.0]);
    assert_eq!(t.nodes[1].impurity(), 0.25);
    assert_eq!(t.nodes[4].impurity(), 25.0);
}

#[test]
fn best_first_expands_best_improvement() {
    let (x, y) = staircase();
    let p = CartParams {
        max_leaf_nodes: Some(3),
        ..params()
    };
    let t = fit(&x, 1, &y, 1, &p);
    assert_eq!(t.nodes.len(), 5);
    assert_eq!(split_of(&t.nodes[0]), (0, 4.5, 1, 2));
    assert_eq!(leaf_value(&t.nodes[1]), &[0.5]);
    assert_eq!(split_of(&t.nodes[2]), (0, 6.5, 3, 4));
    assert_eq!(leaf_value(&t.nodes[3]), &[10.0]);
    assert_eq!(leaf_value(&t.nodes[4]), &[20.0]);

    let p2 = CartParams {
        max_leaf_nodes: Some(2),
        ..params()
    };
    let t2 = fit(&x, 1, &y, 1, &p2);
    assert_eq!(t2.nodes.len(), 3);
    assert_eq!(leaf_value(&t2.nodes[1]), &[0.5]);
    assert_eq!(leaf_value(&t2.nodes[2]), &[15.0]);

    // Enough leaves: the same tree as depth-first, in creation order 0, (1, 2), (3, 4), (5, 6).
    let p4 = CartParams {
        max_leaf_nodes: Some(100),
        ..params()
    };
    let t4 = fit(&x, 1, &y, 1, &p4);
    assert_eq!(t4.nodes.len(), 7);
    assert_eq!(split_of(&t4.nodes[2]), (0, 6.5, 3, 4));
    assert_eq!(split_of(&t4.nodes[1]), (0, 2.5, 5, 6));
}

#[test]
fn max_depth_limits_depth() {
    let (x, y) = staircase();
    for (d, nodes) in [(1, 3), (2, 7), (3, 7)] {
        let p = CartParams {
            max_depth: Some(d),
            ..params()
        };
        let t = fit(&x, 1, &y, 1, &p);
        assert_eq!(t.nodes.len(), nodes);
        assert!(t.depth() <= d);
        let bf = CartParams {
            max_leaf_nodes: Some(8),
            ..p
        };
        assert_eq!(fit(&x, 1, &y, 1, &bf).nodes.len(), nodes);
    }
}

#[test]
fn min_samples_leaf_and_split() {
    let x: Vec<f32> = (1..=6).map(|i| i as f32).collect();
    let y = [0.0, 0.0, 0.0, 0.0, 0.0, 100.0];
    let t = fit(&x, 1, &y, 1, &params());
    assert_eq!(split_of(&t.nodes[0]).1, 5.5);
    // With 2 samples per leaf the outlier can't be isolated: proxy 100^2 / (6 - p) is largest
    // at p = 4.
    let p = CartParams {
        min_samples_leaf: 2,
        ..params()
    };
    let t = fit(&x, 1, &y, 1, &p);
    assert_eq!(split_of(&t.nodes[0]).1, 4.5);
    assert!(t.nodes.iter().all(|n| n.n_samples() >= 2));
    // min_samples_split = 7 > 6: no split at all.
    let p = CartParams {
        min_samples_split: 7,
        ..params()
    };
    assert_eq!(fit(&x, 1, &y, 1, &p).nodes.len(), 1);
}

#[test]
fn equal_improvement_ties_follow_the_feature_visiting_order() {
    // Two identical features: every split has exactly equal improvement on both, so the first
    // feature visited wins. The first visited is features[rand_int(0, 2)].
    let xs = [0.3f32, 0.1, 0.7, 0.2, 0.9, 0.5];
    let x: Vec<f32> = xs.iter().flat_map(|&v| [v, v]).collect();
    let y = [1.0, 0.0, 3.0, 0.5, 4.0, 2.0];
    let mut seen = [false; 2];
    for rs in 0..20 {
        let p = CartParams {
            random_state: rs,
            max_leaf_nodes: Some(2),
            ..params()
        };
        let t = fit(&x, 2, &y, 1, &p);
        let mut state = sklearn_rand_r_state(rs);
        let first = rng::rand_int(0, 2, &mut state);
        assert_eq!(split_of(&t.nodes[0]).0, first, "random_state {rs}");
        seen[first] = true;
    }
    assert_eq!(seen, [true, true]);
}

#[test]
fn threshold_fallback_for_adjacent_floats() {
    // Midpoint of two adjacent f32s is exact in f64; sklearn keeps it.
    let a = 1.0f32;
    let b = a.next_up().next_up().next_up();
    let t = fit(&[a, b], 1, &[0.0, 1.0], 1, &params());
    let (_, thr, _, _) = split_of(&t.nodes[0]);
    assert_eq!(thr, f64::from(a) / 2.0 + f64::from(b) / 2.0);
    assert!(f64::from(a) < thr && thr < f64::from(b));
    match &t.nodes[0] {
        CartNode::Split { threshold, .. } => assert_eq!(*threshold, a.next_up()),
        CartNode::Leaf { .. } => unreachable!(),
    }
    assert_eq!(midpoint_threshold(1.0, 2.0), 1.5);
    assert_eq!(midpoint_threshold(f32::MAX.next_down(), f32::MAX), {
        let (a, b) = (f64::from(f32::MAX.next_down()), f64::from(f32::MAX));
        a / 2.0 + b / 2.0
    });
}

#[test]
fn errors() {
    let p = params();
    assert_eq!(fit_regression_tree(&[], 1, &[], 1, &p), Err(CartError::NoSamples));
    assert_eq!(
        fit_regression_tree(&[1.0], 0, &[1.0], 1, &p),
        Err(CartError::ZeroDimension("n_features"))
    );
    assert!(matches!(
        fit_regression_tree(&[1.0, 2.0, 3.0], 2, &[1.0], 1, &p),
        Err(CartError::ShapeMismatch { what: "x", .. })
    ));
    assert!(matches!(
        fit_regression_tree(&[1.0, 2.0], 1, &[1.0], 1, &p),
        Err(CartError::ShapeMismatch { what: "y", .. })
    ));
    assert_eq!(
        fit_regression_tree(&[1.0, f32::NAN], 1, &[1.0, 2.0], 1, &p),
        Err(CartError::NonFinite { what: "x", index: 1 })
    );
    assert_eq!(
        fit_regression_tree(&[1.0, 2.0], 1, &[f64::INFINITY, 2.0], 1, &p),
        Err(CartError::NonFinite { what: "y", index: 0 })
    );
    for bad in [
        CartParams {
            max_leaf_nodes: Some(1),
            ..p
        },
        CartParams {
            max_depth: Some(0),
            ..p
        },
        CartParams {
            min_samples_split: 1,
            ..p
        },
        CartParams {
            min_samples_leaf: 0,
            ..p
        },
    ] {
        let e = fit_regression_tree(&[1.0, 2.0], 1, &[1.0, 2.0], 1, &bad).unwrap_err();
        assert!(matches!(e, CartError::InvalidParam { .. }), "{e}");
    }
}

#[test]
fn workspace_reuse_gives_identical_trees() {
    let (x, y) = random_data(300, 3, 2, 9);
    let mut ws = CartWorkspace::new();
    let p = CartParams {
        max_leaf_nodes: Some(16),
        ..params()
    };
    let a = ws.fit(&x, 3, &y, 2, &p).unwrap();
    let _ = ws.fit(&x[..150 * 3], 3, &y[..150 * 2], 2, &params()).unwrap();
    let b = ws.fit(&x, 3, &y, 2, &p).unwrap();
    assert_eq!(a, b);
    assert_eq!(a, fit(&x, 3, &y, 2, &p));
}

// ---------------------------------------------------------------- f32 thresholds

fn check_threshold(t: f64) {
    let t32 = f32_threshold_below(t);
    assert!(f64::from(t32) <= t);
    assert!(f64::from(t32.next_up()) > t, "{t} -> {t32} is not the largest");
    for x in [
        t32,
        t32.next_up(),
        t32.next_down(),
        t32.next_up().next_up(),
        t as f32,
        (t as f32).next_up(),
        (t as f32).next_down(),
    ] {
        assert_eq!(x <= t32, f64::from(x) <= t, "x = {x:e}, t = {t:e}");
    }
}

#[test]
fn f32_threshold_boundaries() {
    for (a, b) in [
        (1.0f32, 2.0f32),
        (1.0, 1.0f32.next_up()),
        (-1.0f32.next_up(), -1.0),
        (-0.5, 0.25),
        (-0.0, 0.0f32.next_up()),
        (f32::MIN_POSITIVE, f32::MIN_POSITIVE.next_up()),
        (f32::MAX.next_down(), f32::MAX),
        (f32::MIN, f32::MIN.next_up()),
        (3.0e-7, 3.0000003e-7),
    ] {
        let t = midpoint_threshold(a, b);
        check_threshold(t);
        let t32 = f32_threshold_below(t);
        assert!(a <= t32 && t32 < b, "{a} {t32} {b}");
    }
    // Thresholds that are exactly f32 values (the x[p-1] fallback) are kept.
    assert_eq!(f32_threshold_below(1.5), 1.5);
    assert_eq!(f32_threshold_below(-0.75), -0.75);
    check_threshold(0.1);
    check_threshold(-0.1);
}

// ---------------------------------------------------------------- property tests

/// Deterministic pseudo-random data (splitmix64).
fn random_data(n: usize, nf: usize, no: usize, seed: u64) -> (Vec<f32>, Vec<f64>) {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut x = Vec::with_capacity(n * nf);
    for _ in 0..n {
        for f in 0..nf {
            let u = next();
            // The last feature has many duplicated values.
            x.push(if f + 1 == nf && nf > 1 {
                (u * 8.0).floor() as f32
            } else {
                (u * 4.0 - 2.0) as f32
            });
        }
    }
    let mut y = Vec::with_capacity(n * no);
    for i in 0..n {
        for k in 0..no {
            let xi = f64::from(x[i * nf + k % nf]);
            y.push((xi * (k + 1) as f64).sin() + 0.3 * next());
        }
    }
    (x, y)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn f32_threshold_is_exact(t in -1.0e30f64..1.0e30, scale in -40i32..40) {
        check_threshold(t * 2f64.powi(scale) / 1.0e30);
    }

    /// Every training row lands in a leaf whose value is the mean of exactly the rows it gets.
    #[test]
    fn leaves_hold_the_mean_of_their_rows(
        n in 1usize..80,
        nf in 1usize..4,
        no in 1usize..5,
        seed in any::<u64>(),
        levels in prop_oneof![Just(0u32), 2u32..6],
        max_leaf_nodes in prop::option::of(2usize..20),
        max_depth in prop::option::of(1usize..6),
        min_samples_leaf in 1usize..4,
        min_samples_split in 2usize..6,
        random_state in any::<u32>(),
    ) {
        let (mut x, y) = random_data(n, nf, no, seed);
        if levels > 0 {
            for v in &mut x {
                *v = (*v * levels as f32).round();
            }
        }
        let p = CartParams { max_leaf_nodes, max_depth, min_samples_split, min_samples_leaf, random_state };
        let t = fit_regression_tree(&x, nf, &y, no, &p).unwrap();
        prop_assert_eq!(t.n_outputs, no);
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); t.nodes.len()];
        for i in 0..n {
            let leaf = t.apply(&x[i * nf..(i + 1) * nf]);
            prop_assert!(t.nodes[leaf].is_leaf());
            rows[leaf].push(i);
        }
        for (id, node) in t.nodes.iter().enumerate() {
            match node {
                CartNode::Leaf { value, n_samples, .. } => {
                    prop_assert_eq!(rows[id].len(), *n_samples);
                    prop_assert!(*n_samples >= min_samples_leaf.min(n));
                    for k in 0..no {
                        let mean = rows[id].iter().map(|&i| y[i * no + k]).sum::<f64>()
                            / rows[id].len() as f64;
                        prop_assert!((value[k] - mean).abs() <= 1e-12 * (1.0 + mean.abs()),
                            "leaf {} output {}: {} vs {}", id, k, value[k], mean);
                    }
                }
                CartNode::Split { left, right, n_samples, feature, threshold, threshold_f64, .. } => {
                    prop_assert!(*left > id && *right > id);
                    prop_assert_eq!(t.nodes[*left].n_samples() + t.nodes[*right].n_samples(), *n_samples);
                    prop_assert!(*feature < nf);
                    prop_assert_eq!(*threshold, f32_threshold_below(*threshold_f64));
                }
            }
        }
        if let Some(m) = max_leaf_nodes {
            prop_assert!(t.n_leaves() <= m);
        }
        if let Some(d) = max_depth {
            prop_assert!(t.depth() <= d);
        }
    }
}

// ---------------------------------------------------------------- scikit-learn fixtures

#[derive(Debug, Deserialize)]
struct Dataset {
    name: String,
    sklearn_version: String,
    n: usize,
    n_features: usize,
    x_int: Vec<i64>,
    x_exp: Vec<i32>,
    #[serde(default)]
    y: Option<Vec<String>>,
    #[serde(default)]
    y_int: Option<Vec<i64>>,
    #[serde(default)]
    y_exp: Option<i32>,
    fits: Vec<Fit>,
}

#[derive(Debug, Deserialize)]
struct Fit {
    n_outputs: usize,
    max_leaf_nodes: Option<usize>,
    max_depth: Option<usize>,
    min_samples_split: usize,
    min_samples_leaf: usize,
    random_state: u32,
    rand_r_state: u32,
    tree: SkTree,
}

#[derive(Debug, Deserialize)]
struct SkTree {
    children_left: Vec<i64>,
    children_right: Vec<i64>,
    feature: Vec<i64>,
    threshold: Vec<String>,
    value: Vec<Vec<String>>,
    n_node_samples: Vec<usize>,
    impurity: Vec<String>,
}

fn num(s: &str) -> f64 {
    s.parse().unwrap()
}

const FIXTURES: [&str; 5] = ["n50", "n500", "n2000", "near_ties", "dup_cols"];

fn load(name: &str) -> Dataset {
    let path = format!("{}/tests/fixtures/cart/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

fn decode(d: &Dataset) -> (Vec<f32>, Vec<f64>) {
    let nf = d.n_features;
    let x: Vec<f32> = d
        .x_int
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            assert!(k.abs() < 1 << 24);
            k as f32 * 2f32.powi(d.x_exp[i % nf])
        })
        .collect();
    let y: Vec<f64> = match (&d.y, &d.y_int, d.y_exp) {
        (Some(y), _, _) => y.iter().map(|s| num(s)).collect(),
        (None, Some(yi), Some(e)) => yi.iter().map(|&k| k as f64 * 2f64.powi(e)).collect(),
        _ => panic!("{}: no y", d.name),
    };
    assert_eq!(x.len(), d.n * nf);
    assert_eq!(y.len(), d.n * 2);
    (x, y)
}

/// Compares one fit against sklearn; returns (nodes, nodes whose value and impurity are
/// bit-identical).
fn compare(d: &Dataset, x: &[f32], y2: &[f64], fit: &Fit) -> (usize, usize) {
    let tag = format!(
        "{} n_outputs={} max_leaf_nodes={:?} max_depth={:?} random_state={}",
        d.name, fit.n_outputs, fit.max_leaf_nodes, fit.max_depth, fit.random_state
    );
    assert_eq!(sklearn_rand_r_state(fit.random_state), fit.rand_r_state, "{tag}");
    let no = fit.n_outputs;
    let y: Vec<f64> = (0..d.n).flat_map(|i| &y2[i * 2..i * 2 + no]).copied().collect();
    let p = CartParams {
        max_leaf_nodes: fit.max_leaf_nodes,
        max_depth: fit.max_depth,
        min_samples_split: fit.min_samples_split,
        min_samples_leaf: fit.min_samples_leaf,
        random_state: fit.random_state,
    };
    let t = fit_regression_tree(x, d.n_features, &y, no, &p).unwrap();
    let sk = &fit.tree;
    assert_eq!(t.nodes.len(), sk.feature.len(), "{tag}: node count");
    let mut exact = 0;
    for (i, node) in t.nodes.iter().enumerate() {
        assert_eq!(node.n_samples(), sk.n_node_samples[i], "{tag}: node {i} n_samples");
        let imp = num(&sk.impurity[i]);
        let scale = 1.0 + num(&sk.impurity[0]).abs();
        assert!(
            (node.impurity() - imp).abs() <= 1e-12 * scale,
            "{tag}: node {i} impurity {} vs {imp}",
            node.impurity()
        );
        let mut bit_exact = node.impurity() == imp;
        match node {
            CartNode::Split {
                feature,
                threshold,
                threshold_f64,
                left,
                right,
                ..
            } => {
                assert_eq!(*feature as i64, sk.feature[i], "{tag}: node {i} feature");
                assert_eq!(
                    threshold_f64.to_bits(),
                    num(&sk.threshold[i]).to_bits(),
                    "{tag}: node {i} threshold"
                );
                assert_eq!(*threshold, f32_threshold_below(*threshold_f64));
                assert_eq!(*left as i64, sk.children_left[i], "{tag}: node {i} left");
                assert_eq!(*right as i64, sk.children_right[i], "{tag}: node {i} right");
            }
            CartNode::Leaf { value, .. } => {
                assert_eq!(sk.children_left[i], -1, "{tag}: node {i} should split");
                for (k, v) in value.iter().enumerate() {
                    let skv = num(&sk.value[i][k]);
                    assert!(
                        (v - skv).abs() <= 1e-12 * skv.abs().max(1e-300),
                        "{tag}: node {i} value[{k}] {v} vs {skv}"
                    );
                    bit_exact &= *v == skv;
                }
            }
        }
        exact += usize::from(bit_exact);
    }
    // The f32 thresholds route every training row exactly like sklearn's f64 comparison.
    for i in 0..d.n {
        let row = &x[i * d.n_features..(i + 1) * d.n_features];
        let mut j = 0usize;
        while sk.children_left[j] >= 0 {
            let f = sk.feature[j] as usize;
            j = if f64::from(row[f]) <= num(&sk.threshold[j]) {
                sk.children_left[j] as usize
            } else {
                sk.children_right[j] as usize
            };
        }
        assert_eq!(t.apply(row), j, "{tag}: row {i}");
    }
    (t.nodes.len(), exact)
}

#[test]
fn matches_sklearn_fixtures() {
    let mut total = (0, 0, 0);
    for name in FIXTURES {
        let d = load(name);
        assert!(d.sklearn_version.starts_with("1.2."), "{}", d.sklearn_version);
        let (x, y) = decode(&d);
        for fit in &d.fits {
            let (nodes, exact) = compare(&d, &x, &y, fit);
            total.0 += 1;
            total.1 += nodes;
            total.2 += exact;
        }
    }
    eprintln!(
        "sklearn fixtures: {} fits, {} nodes, {} with bit-identical value and impurity",
        total.0, total.1, total.2
    );
    assert!(total.0 >= 40);
}

// ---------------------------------------------------------------- timing

/// Best and median per-fit time over batches of fits (the machine is shared: the minimum is
/// the meaningful figure).
fn time_fits(ws: &mut CartWorkspace, x: &[f32], y: &[f64], p: &CartParams) -> (f64, f64) {
    let mut batches: Vec<f64> = (0..15)
        .map(|_| {
            let start = std::time::Instant::now();
            for _ in 0..20 {
                std::hint::black_box(ws.fit(x, 3, y, 2, p).unwrap());
            }
            start.elapsed().as_secs_f64() * 1e3 / 20.0
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    (batches[0], batches[batches.len() / 2])
}

/// `cargo test --release -- --ignored --nocapture fit_timing`
#[test]
#[ignore]
fn fit_timing() {
    // Third feature with 8 distinct values, as in `random_data`; and all three continuous.
    let (x, y) = random_data(10_000, 3, 2, 1);
    let (x4, _) = random_data(10_000, 4, 2, 2);
    let x_cont: Vec<f32> = x4.chunks(4).flat_map(|r| r[..3].to_vec()).collect();
    let mut ws = CartWorkspace::new();
    for (data, x) in [("8-valued x2", &x), ("continuous", &x_cont)] {
        for (max_leaf_nodes, max_depth, label) in [
            (Some(32), None, "32 leaves (best-first)"),
            (Some(2), None, "2 leaves (best-first)"),
            (None, Some(5), "max_depth 5 (depth-first)"),
        ] {
            let p = CartParams {
                max_leaf_nodes,
                max_depth,
                ..params()
            };
            let t = ws.fit(x, 3, &y, 2, &p).unwrap();
            let (best, median) = time_fits(&mut ws, x, &y, &p);
            eprintln!(
                "fit n=10000, 3 features ({data}), 2 outputs, {label}, {} leaves: best {best:.3} ms, median {median:.3} ms",
                t.n_leaves()
            );
        }
    }
}

/// Compares against every `*.json` fixture in `$CART_SKLEARN_DIR`, e.g. the random ones
/// written by `record_sklearn.py --stress DIR COUNT SEED`, and reports all mismatches:
/// `CART_SKLEARN_DIR=/tmp/x cargo test --release -- --ignored --nocapture sklearn_stress`
#[test]
#[ignore]
fn sklearn_stress() {
    let Ok(dir) = std::env::var("CART_SKLEARN_DIR") else {
        eprintln!("CART_SKLEARN_DIR not set");
        return;
    };
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    let (mut fits, mut failed, mut nodes, mut exact) = (0, 0, 0, 0);
    for path in paths {
        let d: Dataset = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let (x, y) = decode(&d);
        for fit in &d.fits {
            fits += 1;
            match std::panic::catch_unwind(|| compare(&d, &x, &y, fit)) {
                Ok((a, b)) => {
                    nodes += a;
                    exact += b;
                }
                Err(_) => failed += 1,
            }
        }
    }
    eprintln!("{fits} fits, {failed} mismatched; {nodes} nodes, {exact} bit-identical");
    assert_eq!(failed, 0);
}

#[test]
#[ignore]
fn init_timing() {
    let (x, y) = random_data(10_000, 3, 2, 1);
    let mut ws = CartWorkspace::new();
    let mut best = f64::INFINITY;
    for _ in 0..30 {
        let start = std::time::Instant::now();
        for _ in 0..20 {
            let mut b = Builder {
                ws: &mut ws,
                x: &x,
                y: &y,
                n: 10_000,
                nf: 3,
                no: 2,
                min_samples_leaf: 1,
                min_samples_split: 2,
                max_depth: 100,
                rand_state: 1,
                sq_sum_total: 0.0,
            };
            b.init();
            std::hint::black_box(&ws.sorted_idx);
        }
        best = best.min(start.elapsed().as_secs_f64() * 1e3 / 20.0);
    }
    eprintln!("init (presort): {best:.3} ms");
}

#[test]
fn ordered_bits_round_trip_and_order() {
    let vals = [
        f32::MIN,
        -1.5,
        -f32::MIN_POSITIVE,
        -1e-45,
        -0.0,
        0.0,
        1e-45,
        0.1,
        1.0,
        f32::MAX,
    ];
    for w in vals.windows(2) {
        assert!(ordered_bits(w[0]) < ordered_bits(w[1]), "{w:?}");
    }
    for v in vals {
        assert_eq!(from_ordered_bits(ordered_bits(v)).to_bits(), v.to_bits());
    }
}
