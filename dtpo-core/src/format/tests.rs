use super::*;
use proptest::prelude::*;
use std::string::String;

const VALID: &str = r#"{
  "format": "dtpo-tree", "version": 1, "env": "Pendulum-v1",
  "features": ["cos_theta", "sin_theta", "theta_dot"],
  "action": {"kind": "continuous", "low": [-2.0], "high": [2.0]},
  "obs_encoding": {"kind": "f32"},
  "nodes": [
    {"feature": 2, "threshold": -0.4312, "left": 1, "right": 2},
    {"mean": [-2.0], "std": [0.1]},
    {"feature": 0, "threshold": 0.5, "left": 3, "right": 4},
    {"mean": [1.375], "std": [0.1]},
    {"mean": [0.5], "std": [0.2], "samples": 7}
  ],
  "training": {"algorithm": "dtpo-c", "seed": 1}
}"#;

const DISCRETE: &str = r#"{
  "format": "dtpo-tree", "version": 1, "env": "Pendulum-v1",
  "features": ["cos_theta", "sin_theta", "theta_dot"],
  "action": {"kind": "discrete", "values": [[-2.0], [0.0], [2.0]]},
  "obs_encoding": {"kind": "f32"},
  "nodes": [
    {"feature": 1, "threshold": 0.0, "left": 1, "right": 2},
    {"action": 1, "probs": [0.1, 0.8, 0.1]},
    {"action": 2, "probs": [0.2, 0.2, 0.6]}
  ]
}"#;

fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "fixture lacks {from}");
    text.replacen(from, to, 1)
}

fn err(text: &str) -> FormatError {
    read_tree_json(text.as_bytes(), ReadOptions::default()).expect_err("should be rejected")
}

fn err_strict(text: &str) -> FormatError {
    read_tree_json(text.as_bytes(), ReadOptions { strict: true }).expect_err("should be rejected")
}

fn node(n: usize) -> Location {
    Location::Node { node: n, field: None }
}

fn nf(n: usize, f: &'static str) -> Location {
    Location::Node {
        node: n,
        field: Some(f),
    }
}

fn fld(p: &str) -> Location {
    Location::Field(p.into())
}

#[test]
fn reads_a_valid_tree_and_renumbers_to_preorder() {
    let doc = read_tree_json(VALID.as_bytes(), ReadOptions { strict: true }).unwrap();
    assert_eq!(doc.features, ["cos_theta", "sin_theta", "theta_dot"]);
    assert_eq!(doc.tree.n_leaves(), 3);
    assert_eq!(doc.source_ids, [0, 1, 2, 3, 4]);
    assert_eq!(doc.samples.as_deref(), Some(&[0, 0, 0, 0, 7][..]));
    assert_eq!(doc.tree.mean(&[0.0, 0.0, -1.0]).unwrap(), &[-2.0]);
    assert_eq!(doc.tree.mean(&[0.5, 0.0, 0.0]).unwrap(), &[1.375]);
    assert_eq!(doc.tree.mean(&[0.6, 0.0, 0.0]).unwrap(), &[0.5]);
    assert_eq!(doc.training["seed"], 1);
    // a non-preorder numbering (sklearn's creation order) reads the same tree
    let shuffled = r#"{"format": "dtpo-tree", "version": 1, "env": "x", "features": ["a"],
      "action": {"kind": "continuous", "low": [-1.0], "high": [1.0]}, "obs_encoding": {"kind": "f32"},
      "nodes": [{"feature": 0, "threshold": 0.0, "left": 1, "right": 2},
                {"feature": 0, "threshold": -0.5, "left": 3, "right": 4},
                {"mean": [1.0], "std": [1.0]}, {"mean": [-1.0], "std": [1.0]}, {"mean": [-0.5], "std": [1.0]}]}"#;
    let d = read_tree_json(shuffled.as_bytes(), ReadOptions::default()).unwrap();
    assert_eq!(d.source_ids, [0, 1, 3, 4, 2]);
    assert_eq!(d.tree.mean(&[0.5]).unwrap(), &[1.0]);
    assert_eq!(d.tree.mean(&[-0.7]).unwrap(), &[-1.0]);
    assert_eq!(d.tree.mean(&[-0.2]).unwrap(), &[-0.5]);
}

#[test]
fn reads_discrete_and_fixed_trees() {
    let d = read_tree_json(DISCRETE.as_bytes(), ReadOptions { strict: true }).unwrap();
    assert_eq!(d.tree.action_index(&[0.0, 0.5, 0.0]).unwrap(), 2);
    assert_eq!(d.tree.action_index(&[0.0, -0.5, 0.0]).unwrap(), 1);
    let fixed = edit(VALID, r#"{"kind": "f32"}"#, r#"{"kind": "fixed", "frac_bits": 16}"#);
    let d = read_tree_json(fixed.as_bytes(), ReadOptions::default()).unwrap();
    assert_eq!(d.obs_encoding, ObsEncoding::Fixed(FixedPoint::new(16).unwrap()));
}

#[test]
fn every_document_rule_has_its_error() {
    let cases: &[(String, Location, ErrorKind)] = &[
        (
            "[]".into(),
            Location::Document,
            ErrorKind::WrongType { expected: "an object" },
        ),
        (
            edit(VALID, r#""format": "dtpo-tree","#, ""),
            fld("format"),
            ErrorKind::Missing,
        ),
        (
            edit(VALID, "dtpo-tree", "other"),
            fld("format"),
            ErrorKind::WrongFormat("other".into()),
        ),
        (
            edit(VALID, r#""version": 1"#, r#""version": 2"#),
            fld("version"),
            ErrorKind::UnsupportedVersion(2),
        ),
        (
            edit(VALID, r#""version": 1"#, r#""version": "1""#),
            fld("version"),
            ErrorKind::WrongType {
                expected: "a non-negative integer",
            },
        ),
        (
            edit(VALID, r#""env": "Pendulum-v1","#, ""),
            fld("env"),
            ErrorKind::Missing,
        ),
        (
            edit(VALID, r#"["cos_theta", "sin_theta", "theta_dot"]"#, "[]"),
            fld("features"),
            ErrorKind::Empty,
        ),
        (
            edit(VALID, r#""sin_theta""#, r#""cos_theta""#),
            fld("features[1]"),
            ErrorKind::DuplicateFeature("cos_theta".into()),
        ),
        (
            edit(VALID, r#""sin_theta""#, r#""""#),
            fld("features[1]"),
            ErrorKind::Empty,
        ),
        (
            edit(VALID, r#""sin_theta""#, "3"),
            fld("features[1]"),
            ErrorKind::WrongType { expected: "a string" },
        ),
        (
            edit(VALID, r#""kind": "continuous""#, r#""kind": "hybrid""#),
            fld("action.kind"),
            ErrorKind::UnknownKind("hybrid".into()),
        ),
        (
            edit(VALID, r#""low": [-2.0]"#, r#""low": []"#),
            fld("action.low"),
            ErrorKind::Empty,
        ),
        (
            edit(VALID, r#""high": [2.0]"#, r#""high": [2.0, 3.0]"#),
            fld("action.high"),
            ErrorKind::Length { expected: 1, found: 2 },
        ),
        (
            edit(VALID, r#""high": [2.0]"#, r#""high": [-3.0]"#),
            fld("action.low[0]"),
            ErrorKind::LowAboveHigh,
        ),
        (
            edit(VALID, r#""high": [2.0]"#, r#""high": [1e39]"#),
            fld("action.high"),
            ErrorKind::NotFinite,
        ),
        (
            edit(DISCRETE, "[[-2.0], [0.0], [2.0]]", "[]"),
            fld("action.values"),
            ErrorKind::Empty,
        ),
        (
            edit(DISCRETE, "[[-2.0], [0.0], [2.0]]", "[[-2.0], [0.0, 1.0], [2.0]]"),
            fld("action.values[1]"),
            ErrorKind::Length { expected: 1, found: 2 },
        ),
        (
            edit(VALID, r#"{"kind": "f32"}"#, r#"{"kind": "f16"}"#),
            fld("obs_encoding.kind"),
            ErrorKind::UnknownKind("f16".into()),
        ),
        (
            edit(VALID, r#"{"kind": "f32"}"#, r#"{"kind": "fixed", "frac_bits": 40}"#),
            fld("obs_encoding.frac_bits"),
            ErrorKind::BadFracBits(40),
        ),
        (
            edit(VALID, r#""obs_encoding": {"kind": "f32"},"#, ""),
            fld("obs_encoding"),
            ErrorKind::Missing,
        ),
        (
            edit(
                VALID,
                r#""training": {"algorithm": "dtpo-c", "seed": 1}"#,
                r#""training": 3"#,
            ),
            fld("training"),
            ErrorKind::WrongType { expected: "an object" },
        ),
    ];
    for (text, location, kind) in cases {
        let e = err(text);
        assert_eq!((&e.location, &e.kind), (location, kind), "{e}");
    }
    let bad_json = err("{\"format\": ");
    assert!(matches!(bad_json.kind, ErrorKind::Json { line: 1, .. }), "{bad_json}");
    assert!(bad_json.to_string().starts_with("document: invalid JSON at line 1"));
}

#[test]
fn every_node_rule_has_its_error() {
    let split0 = r#"{"feature": 2, "threshold": -0.4312, "left": 1, "right": 2}"#;
    let leaf1 = r#"{"mean": [-2.0], "std": [0.1]}"#;
    let cases: &[(String, Location, ErrorKind)] = &[
        (
            edit(VALID, split0, "3"),
            node(0),
            ErrorKind::WrongType { expected: "an object" },
        ),
        (edit(VALID, split0, "{}"), node(0), ErrorKind::NeitherSplitNorLeaf),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": [0.1], "left": 1}"#),
            node(1),
            ErrorKind::Ambiguous,
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": [0.1], "probs": [1.0]}"#),
            node(1),
            ErrorKind::Ambiguous,
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 3, "threshold": 0.0, "left": 1, "right": 2}"#,
            ),
            nf(0, "feature"),
            ErrorKind::FeatureOutOfRange(3),
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 1e40, "left": 1, "right": 2}"#,
            ),
            nf(0, "threshold"),
            ErrorKind::NotFinite,
        ),
        (
            edit(VALID, split0, r#"{"feature": 2, "left": 1, "right": 2}"#),
            nf(0, "threshold"),
            ErrorKind::Missing,
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": "x", "left": 1, "right": 2}"#,
            ),
            nf(0, "threshold"),
            ErrorKind::WrongType { expected: "a number" },
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 0.0, "left": 1, "right": 9}"#,
            ),
            nf(0, "right"),
            ErrorKind::ChildOutOfRange(9),
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 0.0, "left": -1, "right": 2}"#,
            ),
            nf(0, "left"),
            ErrorKind::WrongType {
                expected: "a non-negative integer",
            },
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 0.0, "left": 0, "right": 2}"#,
            ),
            nf(0, "left"),
            ErrorKind::ChildNotAfterParent(0),
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 0.0, "left": 2, "right": 2}"#,
            ),
            nf(0, "right"),
            ErrorKind::SharedChild {
                child: 2,
                first_parent: 0,
            },
        ),
        (
            edit(VALID, r#""left": 3, "right": 4"#, r#""left": 1, "right": 4"#),
            nf(2, "left"),
            ErrorKind::ChildNotAfterParent(1),
        ),
        (
            edit(
                VALID,
                split0,
                r#"{"feature": 2, "threshold": 0.0, "left": 1, "right": 3}"#,
            ),
            nf(2, "left"),
            ErrorKind::SharedChild {
                child: 3,
                first_parent: 0,
            },
        ),
        (
            edit(VALID, leaf1, r#"{"action": 0, "probs": [1.0]}"#),
            node(1),
            ErrorKind::LeafKindMismatch,
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0, 1.0], "std": [0.1]}"#),
            nf(1, "mean"),
            ErrorKind::Length { expected: 1, found: 2 },
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": []}"#),
            nf(1, "std"),
            ErrorKind::Length { expected: 1, found: 0 },
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.5], "std": [0.1]}"#),
            nf(1, "mean"),
            ErrorKind::MeanOutOfBounds,
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": [0.0]}"#),
            nf(1, "std"),
            ErrorKind::NonPositiveStd,
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": [-1e300]}"#),
            nf(1, "std"),
            ErrorKind::NotFinite,
        ),
        (
            edit(VALID, leaf1, r#"{"mean": [-2.0], "std": [0.1], "samples": -3}"#),
            nf(1, "samples"),
            ErrorKind::WrongType {
                expected: "a non-negative integer",
            },
        ),
        (
            edit(DISCRETE, r#""action": 1, "probs""#, r#""action": 3, "probs""#),
            nf(1, "action"),
            ErrorKind::ActionOutOfRange(3),
        ),
        (
            edit(DISCRETE, "[0.1, 0.8, 0.1]", "[0.1, 0.9]"),
            nf(1, "probs"),
            ErrorKind::Length { expected: 3, found: 2 },
        ),
        (
            edit(DISCRETE, "[0.1, 0.8, 0.1]", "[-0.1, 1.0, 0.1]"),
            nf(1, "probs"),
            ErrorKind::ProbabilityOutOfRange,
        ),
        (
            edit(DISCRETE, "[0.1, 0.8, 0.1]", "[0.1, 0.5, 0.1]"),
            nf(1, "probs"),
            ErrorKind::ProbabilitySum(0.70000005),
        ),
        (
            edit(DISCRETE, r#""action": 1, "probs""#, r#""action": 0, "probs""#),
            nf(1, "action"),
            ErrorKind::NotArgmax { expected: 1 },
        ),
        (
            edit(
                DISCRETE,
                r#"{"action": 2, "probs": [0.2, 0.2, 0.6]}"#,
                r#"{"mean": [1.0], "std": [1.0]}"#,
            ),
            node(2),
            ErrorKind::LeafKindMismatch,
        ),
    ];
    for (text, location, kind) in cases {
        let e = err(text);
        assert_eq!((&e.location, &e.kind), (location, kind), "{e}");
    }
    // unreachable: an extra leaf no split points at
    let extra = edit(
        VALID,
        r#"{"mean": [0.5], "std": [0.2], "samples": 7}"#,
        r#"{"mean": [0.5], "std": [0.2]}, {"mean": [0.5], "std": [0.2]}"#,
    );
    let e = err(&extra);
    assert_eq!((e.location, e.kind), (node(5), ErrorKind::Unreachable));
    // off the fixed-point grid
    let fixed = edit(VALID, r#"{"kind": "f32"}"#, r#"{"kind": "fixed", "frac_bits": 2}"#);
    let e = err(&fixed);
    assert_eq!((e.location, e.kind), (nf(3, "mean"), ErrorKind::OffGrid));
    // empty nodes
    let e = err(&edit(
        VALID,
        &VALID[VALID.find("[\n    {\"feature\"").unwrap()..VALID.find("],\n  \"training\"").unwrap() + 1],
        "[]",
    ));
    assert_eq!((e.location, e.kind), (fld("nodes"), ErrorKind::Empty));
}

#[test]
fn strict_mode_rejects_unknown_fields_but_lenient_ignores_them() {
    for (text, location) in [
        (edit(VALID, r#""env":"#, r#""colour": 1, "env":"#), Location::Document),
        (
            edit(
                VALID,
                r#""kind": "continuous","#,
                r#""kind": "continuous", "unit": "Nm","#,
            ),
            fld("action"),
        ),
        (
            edit(VALID, r#"{"kind": "f32"}"#, r#"{"kind": "f32", "scale": 1}"#),
            fld("obs_encoding"),
        ),
        (
            edit(
                VALID,
                r#""mean": [-2.0], "std": [0.1]"#,
                r#""mean": [-2.0], "std": [0.1], "note": "x""#,
            ),
            node(1),
        ),
    ] {
        assert!(read_tree_json(text.as_bytes(), ReadOptions::default()).is_ok());
        let e = err_strict(&text);
        assert_eq!(e.location, location, "{e}");
        assert!(matches!(e.kind, ErrorKind::UnknownField(_)));
    }
    // training is free-form even in strict mode
    let t = edit(VALID, r#""seed": 1"#, r#""seed": 1, "anything": {"goes": [1, 2]}"#);
    assert!(read_tree_json(t.as_bytes(), ReadOptions { strict: true }).is_ok());
}

#[test]
fn limits_are_errors_not_crashes() {
    // 600 nested splits: deeper than 512
    let mut nodes = String::new();
    let depth = 600;
    for k in 0..depth {
        let i = 2 * k;
        nodes.push_str(&format!(
            r#"{{"feature": 0, "threshold": {k}.0, "left": {}, "right": {}}}, {{"mean": [0.0], "std": [1.0]}}, "#,
            i + 2,
            i + 1
        ));
    }
    nodes.push_str(r#"{"mean": [0.0], "std": [1.0]}"#);
    let text = format!(
        r#"{{"format": "dtpo-tree", "version": 1, "env": "x", "features": ["a"], "action": {{"kind": "continuous", "low": [-1.0], "high": [1.0]}}, "obs_encoding": {{"kind": "f32"}}, "nodes": [{nodes}]}}"#
    );
    let e = err(&text);
    assert_eq!(e.kind, ErrorKind::TooDeep, "{e}");
    assert_eq!(e.location, node(1 + 2 * 512));
}

#[test]
fn too_many_nodes_is_an_error() {
    let mut text = String::from(
        r#"{"format": "dtpo-tree", "version": 1, "env": "x", "features": ["a"], "action": {"kind": "continuous", "low": [-1.0], "high": [1.0]}, "obs_encoding": {"kind": "f32"}, "nodes": ["#,
    );
    for i in 0..=MAX_NODES {
        text.push_str(if i == 0 { "0" } else { ",0" });
    }
    text.push_str("]}");
    let e = err(&text);
    assert_eq!(
        (e.location, e.kind),
        (fld("nodes"), ErrorKind::TooManyNodes(MAX_NODES + 1))
    );
}

#[test]
fn written_documents_read_back_identically() {
    let doc = read_tree_json(VALID.as_bytes(), ReadOptions::default()).unwrap();
    let text = doc.to_json();
    let back = read_tree_json(text.as_bytes(), ReadOptions { strict: true }).unwrap();
    assert_eq!(back, doc);
    assert_eq!(back.to_json(), text);
    let d = read_tree_json(DISCRETE.as_bytes(), ReadOptions::default()).unwrap();
    assert_eq!(
        read_tree_json(d.to_json().as_bytes(), ReadOptions { strict: true }).unwrap(),
        d
    );
}

/// Random preorder trees whose floats are drawn from raw bit patterns (±0.0, subnormals, ±MAX…).
fn arb_tree() -> impl Strategy<Value = (Vec<Node>, Vec<f32>, f32)> {
    let finite = any::<u32>()
        .prop_map(f32::from_bits)
        .prop_filter("finite", |x| x.is_finite());
    let extreme = prop_oneof![
        Just(0.0f32),
        Just(-0.0f32),
        Just(f32::MAX),
        Just(f32::MIN),
        Just(f32::MIN_POSITIVE),
        Just(f32::from_bits(1)),
        Just(-f32::from_bits(1)),
        Just(f32::EPSILON),
    ];
    let value = prop_oneof![3 => finite, 1 => extreme];
    (1usize..40, proptest::collection::vec(value, 200)).prop_map(|(leaves, pool)| {
        // build a random-shaped tree with `leaves` leaves in preorder
        fn build(n_leaves: usize, pool: &[f32], cursor: &mut usize, nodes: &mut Vec<Node>, params: &mut Vec<f32>) {
            let mut take = || {
                let v = pool[*cursor % pool.len()];
                *cursor += 1;
                v
            };
            if n_leaves == 1 {
                let leaf = (params.len() / 2) as u32;
                nodes.push(Node::Leaf { leaf });
                let std = take().abs();
                params.push(take());
                params.push(if std > 0.0 { std } else { f32::MIN_POSITIVE });
                return;
            }
            let me = nodes.len();
            let threshold = take();
            let feature = threshold.to_bits() % 3;
            nodes.push(Node::Split {
                feature,
                threshold,
                left: me as u32 + 1,
                right: 0,
            });
            let left_leaves = 1 + (take().to_bits() as usize % (n_leaves - 1));
            build(left_leaves, pool, cursor, nodes, params);
            let right = nodes.len() as u32;
            if let Node::Split { right: r, .. } = &mut nodes[me] {
                *r = right;
            }
            build(n_leaves - left_leaves, pool, cursor, nodes, params);
        }
        let (mut nodes, mut params, mut cursor) = (Vec::new(), Vec::new(), 0);
        build(leaves, &pool, &mut cursor, &mut nodes, &mut params);
        let bound = params.iter().step_by(2).fold(0.0f32, |m, v| m.max(v.abs()));
        (nodes, params, bound)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn write_then_read_round_trips_bit_exactly((nodes, params, bound) in arb_tree()) {
        let tree = TreePolicy::new(3, LeafKind::Continuous { dim: 1 }, nodes, params).unwrap();
        let doc = TreeDocument::new(
            "Pendulum-v1",
            &["a", "b", "c"],
            TreeActions::Continuous { low: vec![-bound], high: vec![bound] },
            tree,
        );
        let back = read_tree_json(doc.to_json().as_bytes(), ReadOptions { strict: true }).unwrap();
        let bits = |t: &OwnedTree| -> (Vec<u32>, Vec<Node>) { (t.params().iter().map(|v| v.to_bits()).collect(), t.nodes().to_vec()) };
        prop_assert_eq!(bits(&back.tree).0, bits(&doc.tree).0);
        for (a, b) in back.tree.nodes().iter().zip(doc.tree.nodes()) {
            match (a, b) {
                (Node::Split { threshold: x, .. }, Node::Split { threshold: y, .. }) => prop_assert_eq!(x.to_bits(), y.to_bits()),
                _ => prop_assert_eq!(a, b),
            }
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = read_tree_json(&bytes, ReadOptions::default());
    }

    #[test]
    fn mutated_valid_documents_never_panic(pos in 0usize..VALID.len(), byte in any::<u8>()) {
        let mut bytes = VALID.as_bytes().to_vec();
        bytes[pos] = byte;
        let _ = read_tree_json(&bytes, ReadOptions { strict: true });
    }
}

/// The reader goes text → f64 → f32; check that this never double-rounds on what the writer
/// prints, over a wide sweep of bit patterns (every exponent, subnormals included).
#[test]
fn shortest_f32_text_reads_back_exactly_over_a_bit_sweep() {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut checked = 0u32;
    for i in 0..2_000_000u32 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let bits = if i < 1 << 16 {
            i.wrapping_mul(65_521)
        } else {
            state as u32
        };
        let x = f32::from_bits(bits);
        if !x.is_finite() {
            continue;
        }
        let text = f32_text(x);
        let v: Value = serde_json::from_str(&text).unwrap();
        let y = v.as_f64().unwrap() as f32;
        assert_eq!(y.to_bits(), x.to_bits(), "{text}");
        checked += 1;
    }
    assert!(checked > 1_900_000);
}
