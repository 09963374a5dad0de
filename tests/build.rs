//! Generates the policies that `tests/codegen.rs` compiles for real: for each case, the
//! tree.json (written to OUT_DIR so that the test's interpreter reads exactly the same tree) and
//! the module dtpo-codegen makes of it, plus `codegen_cases.rs`, which `include!`s every module and
//! lists its functions.

use dtpo_codegen::synth::{RandomTree, random_tree};
use dtpo_codegen::{Code, Layout, ObsBounds, Options, Precision, generate_file};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ObsEncoding, ReadOptions, TreeActions, TreeDocument, read_tree_json};
use dtpo_core::tree::{Leaf, LeafKind, Node, TreePolicy};
use std::fmt::Write as _;
use std::path::PathBuf;

struct Case {
    name: &'static str,
    doc: TreeDocument,
    options: Options,
    /// Random inputs per function (threshold neighbours come on top).
    random_inputs: usize,
}

/// The reference seed-1 tree, in the repository's test data (see `fixtures/trees/README.md`).
fn reference_fixture_path() -> PathBuf {
    PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap())
        .join("fixtures/trees/reference-dtpoc-seed1.tree.json")
}

fn options(precision: Precision) -> Options {
    Options {
        precision: Some(precision),
        ..Options::default()
    }
}

/// Options with the min-expected layout over the observation box `bounds` (`lo:hi,…`).
fn relaid(precision: Precision, bounds: &str) -> Options {
    Options {
        obs_bounds: Some(ObsBounds::parse(bounds).unwrap()),
        layout: Layout::MinExpected,
        ..options(precision)
    }
}

/// The fixture with its leaves turned into a choice among five torques (nearest to the mean),
/// so that equal siblings appear and get merged.
fn discretized(doc: &TreeDocument) -> TreeDocument {
    let torques = [-2.0f32, -1.0, 0.0, 1.0, 2.0];
    let tree = &doc.tree;
    let mut params = Vec::new();
    for l in 0..tree.n_leaves() {
        let Some(Leaf::Continuous { mean, .. }) = tree.leaf_by_id(l) else {
            unreachable!()
        };
        let a = (0..torques.len())
            .min_by(|&i, &j| (torques[i] - mean[0]).abs().total_cmp(&(torques[j] - mean[0]).abs()))
            .unwrap();
        params.extend((0..torques.len()).map(|i| if i == a { 0.6f32 } else { 0.1 }));
    }
    let nodes: Vec<Node> = tree.nodes().to_vec();
    let kind = LeafKind::Discrete { n_actions: 5 };
    let mut out = doc.clone();
    out.tree = TreePolicy::new(doc.features.len(), kind, nodes, params).unwrap();
    out.action = TreeActions::Discrete {
        values: torques.iter().map(|t| vec![*t]).collect(),
    };
    out
}

/// The fixture as a fixed-point tree: leaf means moved onto the Q15.16 grid.
fn fixed_point(doc: &TreeDocument) -> TreeDocument {
    let fp = FixedPoint::new(16).unwrap();
    let tree = &doc.tree;
    let params: Vec<f32> = tree
        .params()
        .chunks(2)
        .flat_map(|p| [fp.dequantize(fp.quantize(p[0])), p[1]])
        .collect();
    let mut out = doc.clone();
    out.tree = TreePolicy::new(doc.features.len(), tree.kind(), tree.nodes().to_vec(), params).unwrap();
    out.obs_encoding = ObsEncoding::Fixed(fp);
    out
}

/// A left comb at the depth limit: 512 nested `if`s.
fn deep_comb() -> TreeDocument {
    let depth = dtpo_core::tree::MAX_DEPTH;
    let mut nodes = Vec::new();
    // Preorder: split 0, split 1, …, split d-1, leaf, then the right leaves from the bottom up.
    for k in 0..depth {
        let right = (2 * depth - k) as u32;
        nodes.push(Node::Split {
            feature: (k % 2) as u32,
            threshold: 1.0 - k as f32 / 256.0,
            left: k as u32 + 1,
            right,
        });
    }
    for leaf in 0..=depth {
        nodes.push(Node::Leaf { leaf: leaf as u32 });
    }
    let params: Vec<f32> = (0..=depth).flat_map(|l| [(l % 7) as f32 * 0.25 - 0.75, 0.5]).collect();
    let tree = TreePolicy::new(2, LeafKind::Continuous { dim: 1 }, nodes, params).unwrap();
    let action = TreeActions::Continuous {
        low: vec![-1.0],
        high: vec![1.0],
    };
    TreeDocument::new("Comb-v0", &["a", "b"], action, tree)
}

fn cases() -> Vec<Case> {
    let fixture_path = reference_fixture_path();
    println!("cargo::rerun-if-changed={}", fixture_path.display());
    let bytes = std::fs::read(&fixture_path).unwrap_or_else(|e| panic!("{}: {e}", fixture_path.display()));
    let fixture = read_tree_json(&bytes, ReadOptions::default()).unwrap();
    let random = |seed, leaves, obs_dim, act_dim, discrete, fixed: Option<u8>, distinct| {
        random_tree(&RandomTree {
            seed,
            leaves,
            obs_dim,
            act_dim,
            discrete,
            fixed: fixed.and_then(FixedPoint::new),
            range: 8.0,
            distinct_outputs: distinct,
            samples: seed % 2 == 0,
        })
    };
    const MILLION: usize = 1_000_000;
    vec![
        Case {
            name: "fixture",
            doc: fixture.clone(),
            options: options(Precision::Both),
            random_inputs: MILLION,
        },
        // The shape for x86-64 speed: f32 comparisons, leaf constants, min-expected layout.
        Case {
            name: "fixture_speed",
            doc: fixture.clone(),
            options: Options {
                code: Code::Speed,
                layout: Layout::MinExpected,
                ..options(Precision::Both)
            },
            random_inputs: MILLION,
        },
        Case {
            name: "fixture_clamped",
            doc: fixture.clone(),
            options: Options {
                fn_name: "pendulum_policy".to_owned(),
                frac_bits: Some(12),
                clamp: true,
                ..options(Precision::Both)
            },
            random_inputs: MILLION,
        },
        Case {
            name: "fixture_discrete",
            doc: discretized(&fixture),
            options: options(Precision::Both),
            random_inputs: MILLION,
        },
        Case {
            name: "fixture_fixed",
            doc: fixed_point(&fixture),
            options: Options::default(),
            random_inputs: MILLION,
        },
        Case {
            name: "random_256",
            doc: random(2, 256, 3, 1, None, None, 24),
            options: options(Precision::Both),
            random_inputs: MILLION,
        },
        Case {
            name: "random_4096",
            doc: random(3, 4096, 4, 2, None, None, 6),
            options: options(Precision::Both),
            random_inputs: MILLION,
        },
        // 28 fraction bits: range ±8, so thresholds beyond it become constant splits.
        Case {
            name: "random_fixed_q28",
            doc: random(4, 1024, 3, 1, None, Some(28), 8),
            options: Options {
                clamp: true,
                ..Options::default()
            },
            random_inputs: MILLION,
        },
        Case {
            name: "random_discrete",
            doc: random(5, 1024, 5, 2, Some(4), None, 4),
            options: Options {
                frac_bits: Some(8),
                ..options(Precision::Both)
            },
            random_inputs: MILLION,
        },
        Case {
            name: "single_leaf",
            doc: random(6, 1, 2, 3, None, None, 4),
            options: Options {
                clamp: true,
                ..options(Precision::Both)
            },
            random_inputs: 1000,
        },
        Case {
            name: "single_action",
            doc: random(7, 9, 2, 1, Some(1), Some(4), 1),
            options: Options::default(),
            random_inputs: 1000,
        },
        // Small random trees that the min-expected layout re-lays (`codegen.rs` checks that it
        // did): few features, ±0.0 and repeated thresholds, few distinct outputs, observation
        // boxes narrower than the thresholds' range (so that some cells have no probability),
        // uniform or sample-weighted inputs.
        Case {
            name: "relaid_f32",
            doc: random(13, 48, 2, 1, None, None, 4),
            options: relaid(Precision::Both, "-3:3,-6:6"),
            random_inputs: 200_000,
        },
        Case {
            name: "relaid_one_feature",
            doc: random(11, 64, 1, 2, None, None, 3),
            options: relaid(Precision::Both, "-5:7"),
            random_inputs: 200_000,
        },
        Case {
            name: "relaid_fixed_samples",
            doc: random(12, 24, 3, 1, None, Some(10), 5),
            options: Options {
                clamp: true,
                ..relaid(Precision::Both, "-8:8,-2:2,-8:1")
            },
            random_inputs: 200_000,
        },
        Case {
            name: "relaid_discrete",
            doc: random(14, 40, 2, 1, Some(3), None, 3),
            options: Options {
                frac_bits: Some(12),
                ..relaid(Precision::Both, "-4:4,-8:8")
            },
            random_inputs: 200_000,
        },
        // At the depth limit the interpreter walks up to 512 nodes per input: every threshold
        // neighbour, but 10^5 random inputs, to keep the dev-profile test time down.
        Case {
            name: "deep_comb",
            doc: deep_comb(),
            options: options(Precision::Both),
            random_inputs: 100_000,
        },
    ]
}

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let out_dir = PathBuf::from(std::env::var_os("OUT_DIR").unwrap());
    let mut index = String::from("// Generated by tests/build.rs.\n\n");
    let mut table = String::from("pub const CASES: &[Case] = &[\n");
    for case in cases() {
        let name = case.name;
        let json = case.doc.to_json();
        let json_name = format!("{name}.tree.json");
        std::fs::write(out_dir.join(&json_name), &json).unwrap();
        let code = generate_file(&json_name, json.as_bytes(), &case.options)
            .unwrap_or_else(|e| panic!("dtpo-codegen failed on case {name}: {e}"));
        std::fs::write(out_dir.join(format!("{name}.rs")), code).unwrap();
        let _ = writeln!(
            index,
            "#[allow(dead_code)] // not every constant is read\npub mod {name} {{\n    include!(concat!(env!(\"OUT_DIR\"), \"/{name}.rs\"));\n}}\n"
        );
        let f = &case.options.fn_name;
        let discrete = matches!(case.doc.action, TreeActions::Discrete { .. });
        let precision = case.options.precision.unwrap_or(match case.doc.obs_encoding {
            ObsEncoding::F32 => Precision::F32,
            ObsEncoding::Fixed(_) => Precision::Both,
        });
        let has_f32 = matches!(precision, Precision::F32 | Precision::Both);
        let frac_bits = match (precision, case.doc.obs_encoding) {
            (Precision::F32, _) => "None".to_owned(),
            (_, ObsEncoding::Fixed(fp)) => format!("Some({})", fp.frac_bits()),
            (_, ObsEncoding::F32) => format!("Some({})", case.options.frac_bits.unwrap_or(16)),
        };
        let some = |yes: bool, text: String| {
            if yes {
                format!("Some({text})")
            } else {
                "None".to_owned()
            }
        };
        let has_fixed = frac_bits != "None";
        let _ = writeln!(
            table,
            "    Case {{\n        name: {name:?},\n        tree_json: include_str!(concat!(env!(\"OUT_DIR\"), \"/{json_name}\")),\n        \
             code: include_str!(concat!(env!(\"OUT_DIR\"), \"/{name}.rs\")),\n        \
             obs_dim: {name}::OBS_DIM,\n        act_dim: {name}::ACT_DIM,\n        features: &{name}::FEATURES,\n        \
             frac_bits: {frac_bits},\n        clamp: {clamp},\n        random_inputs: {random},\n        \
             act: {act},\n        act_index: {act_index},\n        act_fixed: {act_fixed},\n        act_index_fixed: {act_index_fixed},\n    }},",
            clamp = case.options.clamp,
            random = case.random_inputs,
            act = some(
                has_f32,
                format!("|o, out| out.copy_from_slice(&{name}::{f}(o.try_into().unwrap()))")
            ),
            act_index = some(
                has_f32 && discrete,
                format!("|o| {name}::{f}_index(o.try_into().unwrap())")
            ),
            act_fixed = some(
                has_fixed,
                format!("|o, out| out.copy_from_slice(&{name}::{f}_fixed(o.try_into().unwrap()))")
            ),
            act_index_fixed = some(
                has_fixed && discrete,
                format!("|o| {name}::{f}_index_fixed(o.try_into().unwrap())")
            ),
        );
    }
    table.push_str("];\n");
    index.push_str(&table);
    std::fs::write(out_dir.join("codegen_cases.rs"), index).unwrap();
}
