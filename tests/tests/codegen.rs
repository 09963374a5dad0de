//! Generated policies, compiled for real (`build.rs` writes them to OUT_DIR), against
//! dtpo-core's interpreter reading the same tree.json: bit-identical outputs on every threshold,
//! its `next_up`/`next_down`, ±0.0, NaN, ±∞, out-of-range values and (for most trees) 10^6
//! inputs per function; the integer functions against `leaf_id_fixed` on the integer thresholds
//! ±1, `i32::MIN`/`MAX` and as many random integers.

use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ReadOptions, TreeActions, TreeDocument, read_tree_json};
use dtpo_core::tree::Leaf;
use dtpo_tests::inputs::{
    SPECIAL_F32, SPECIAL_I32, for_each_row, pick_f32, pick_i32, threshold_probes, threshold_probes_fixed,
};

type ActF32 = fn(&[f32], &mut [f32]);
type ActI32 = fn(&[i32], &mut [i32]);

/// One generated module and its functions, adapted to slices.
pub struct Case {
    pub name: &'static str,
    pub tree_json: &'static str,
    pub code: &'static str,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub features: &'static [&'static str],
    pub frac_bits: Option<u8>,
    pub clamp: bool,
    pub random_inputs: usize,
    pub act: Option<ActF32>,
    pub act_index: Option<fn(&[f32]) -> usize>,
    pub act_fixed: Option<ActI32>,
    pub act_index_fixed: Option<fn(&[i32]) -> usize>,
}

mod cases {
    use super::Case;
    include!(concat!(env!("OUT_DIR"), "/codegen_cases.rs"));
}

fn doc(case: &Case) -> TreeDocument {
    read_tree_json(case.tree_json.as_bytes(), ReadOptions { strict: true })
        .unwrap_or_else(|e| panic!("{}: {e}", case.name))
}

/// What the interpreter says for `obs`: the leaf's output, as the generated `act` must return it.
fn expected_f32(doc: &TreeDocument, clamp: bool, obs: &[f32], out: &mut [f32]) -> usize {
    let tree = &doc.tree;
    let leaf = tree.leaf_id(obs).unwrap();
    match (tree.leaf_by_id(leaf).unwrap(), &doc.action) {
        (Leaf::Continuous { mean, .. }, TreeActions::Continuous { low, high }) => {
            for d in 0..out.len() {
                out[d] = if clamp {
                    mean[d].max(low[d]).min(high[d])
                } else {
                    mean[d]
                };
            }
            leaf
        }
        (Leaf::Discrete { action, .. }, TreeActions::Discrete { values }) => {
            out.copy_from_slice(&values[action]);
            action
        }
        _ => unreachable!(),
    }
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Runs `check` on every threshold neighbour of every split (other features random), every
/// special value on every feature, then `case.random_inputs` mixed inputs. Returns the count.
fn for_each_f32_input(case: &Case, doc: &TreeDocument, check: impl FnMut(&[f32])) -> usize {
    let probes = threshold_probes(doc);
    let seed = 0x9e37_79b9_7f4a_7c15 ^ case.name.len() as u64;
    for_each_row(
        &probes,
        &SPECIAL_F32,
        case.random_inputs,
        seed,
        |rng, f| pick_f32(rng, &probes[f]),
        check,
    )
}

#[test]
fn generated_f32_policies_match_the_interpreter_bit_for_bit() {
    for case in cases::CASES {
        let doc = doc(case);
        assert_eq!(case.obs_dim, doc.features.len(), "{}", case.name);
        assert_eq!(case.act_dim, doc.action.command_dim(), "{}", case.name);
        assert_eq!(case.features, doc.features.as_slice(), "{}", case.name);
        let Some(act) = case.act else { continue };
        let mut got = vec![0.0f32; case.act_dim];
        let mut want = vec![0.0f32; case.act_dim];
        let mut wrong = 0usize;
        let mut first = None;
        let n = for_each_f32_input(case, &doc, |obs| {
            let leaf_or_action = expected_f32(&doc, case.clamp, obs, &mut want);
            act(obs, &mut got);
            let index_ok = case.act_index.is_none_or(|f| f(obs) == leaf_or_action);
            if bits(&got) != bits(&want) || !index_ok {
                wrong += 1;
                first.get_or_insert_with(|| format!("obs {obs:?}: generated {got:?}, interpreter {want:?}"));
            }
        });
        assert_eq!(
            wrong, 0,
            "{}: {wrong} of {n} inputs differ; first: {first:?}",
            case.name
        );
        assert!(n >= case.random_inputs, "{}", case.name);
    }
}

#[test]
fn generated_fixed_policies_match_integer_evaluation() {
    for case in cases::CASES {
        let (Some(act_fixed), Some(bits)) = (case.act_fixed, case.frac_bits) else {
            continue;
        };
        let doc = doc(case);
        let fp = FixedPoint::new(bits).unwrap();
        let tree = &doc.tree;
        let probes = threshold_probes_fixed(&doc, fp);
        let seed = 0x2545_f491_4f6c_dd1d ^ case.name.len() as u64;
        let mut deq = vec![0.0f32; case.obs_dim];
        let mut got = vec![0i32; case.act_dim];
        let mut via_f32 = vec![0.0f32; case.act_dim];
        let (mut n, mut wrong, mut first) = (0usize, 0usize, None);
        let mut check = |obs: &[i32]| {
            let leaf = tree.leaf_id_fixed(obs, fp).unwrap();
            let (want, index): (Vec<i32>, Option<usize>) = match (tree.leaf_by_id(leaf).unwrap(), &doc.action) {
                (Leaf::Continuous { mean, .. }, TreeActions::Continuous { low, high }) => (
                    (0..case.act_dim)
                        .map(|d| {
                            let q = fp.quantize(mean[d]);
                            if case.clamp {
                                q.max(fp.quantize(low[d])).min(fp.quantize(high[d]))
                            } else {
                                q
                            }
                        })
                        .collect(),
                    None,
                ),
                (Leaf::Discrete { action, .. }, TreeActions::Discrete { values }) => {
                    (values[action].iter().map(|v| fp.quantize(*v)).collect(), Some(action))
                }
                _ => unreachable!(),
            };
            act_fixed(obs, &mut got);
            let mut ok = got == want && index.is_none_or(|a| case.act_index_fixed.is_some_and(|f| f(obs) == a));
            // And the integer function decides as the f32 one on the dequantized input.
            if let Some(act) = case.act {
                for (d, q) in deq.iter_mut().zip(obs) {
                    *d = fp.dequantize(*q);
                }
                act(&deq, &mut via_f32);
                let quantized: Vec<i32> = via_f32.iter().map(|v| fp.quantize(*v)).collect();
                ok &= quantized == got;
            }
            if !ok {
                wrong += 1;
                first.get_or_insert_with(|| {
                    format!("obs {obs:?}: generated {got:?}, interpreter {want:?}, f32 act on dequantized {via_f32:?}")
                });
            }
            n += 1;
        };
        for_each_row(
            &probes,
            &SPECIAL_I32,
            case.random_inputs,
            seed,
            |rng, f| pick_i32(rng, &probes[f], fp),
            &mut check,
        );
        assert_eq!(
            wrong, 0,
            "{}: {wrong} of {n} inputs differ; first: {first:?}",
            case.name
        );
    }
}

#[test]
fn small_trees_with_known_bounds_are_relaid() {
    // The fixture variants (Pendulum-v1's box: min-size, or min-expected for `fixture_speed`)
    // and the `relaid_*` trees (--obs-bounds, min-expected) are re-laid in every function, so
    // the checks above exercise both searches.
    let relaid: Vec<&Case> = cases::CASES
        .iter()
        .filter(|c| c.name.starts_with("fixture") || c.name.starts_with("relaid_"))
        .collect();
    assert!(relaid.len() >= 8);
    for case in relaid {
        let header: Vec<&str> = case.code.lines().take_while(|l| l.starts_with("//")).collect();
        let functions: Vec<&&str> = header.iter().filter(|l| l.contains(" comparisons, ")).collect();
        assert!(!functions.is_empty(), "{}", case.name);
        for line in functions {
            assert!(
                line.contains("(layout min-expected)")
                    || line.contains("(layout min-size)")
                    || line.contains(" as trained: "),
                "{}: {line}",
                case.name
            );
        }
    }
}

/// The code without comments.
fn strip_comments(text: &str) -> String {
    text.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The text of every `pub fn` (up to its closing `}` at column 0) whose first line matches.
fn functions<'a>(code: &'a str, signature: &str) -> Vec<&'a str> {
    code.match_indices("pub fn ")
        .map(|(i, _)| {
            let rest = &code[i..];
            &rest[..rest.find("\n}\n").map_or(rest.len(), |e| e + 2)]
        })
        .filter(|text| text.lines().next().is_some_and(|l| l.contains(signature)))
        .collect()
}

#[test]
fn fixed_point_functions_are_integer_only() {
    for case in cases::CASES.iter().filter(|c| c.act_fixed.is_some()) {
        let integer_fns = functions(case.code, "&[i32; OBS_DIM]");
        assert!(!integer_fns.is_empty(), "{}", case.name);
        for text in integer_fns {
            // Comments may quote the f32 thresholds; the code may not use a float.
            let code = strip_comments(text);
            for word in ["f32", "f64"] {
                assert!(!code.contains(word), "{}: uses {word:?}:\n{text}", case.name);
            }
            let float_literal = code
                .as_bytes()
                .windows(2)
                .any(|w| w[0].is_ascii_digit() && w[1] == b'.');
            assert!(!float_literal, "{}: a float literal in\n{text}", case.name);
        }
    }
}

#[test]
fn generated_code_has_no_panicking_constructs() {
    for case in cases::CASES {
        // The two constructs of the size shape that look like arithmetic cannot panic: the
        // reinterpretation of a feature's bits as `i32` (`(b0 as i32)`), and the leaf value
        // `(i32::from(HIGH[leaf][d]) << 16) | …`, an `i8`/`i16` shifted by a constant into an `i32`
        // (at most 2^31 - 2^16 in magnitude). The leaf index is the chain's constant.
        let mut code = strip_comments(case.code);
        for f in 0..64 {
            code = code.replace(&format!("(b{f} as i32)"), &format!("b{f}"));
        }
        let code = code
            .replace("]) << 16)", "]))")
            .replace("HIGH[leaf]", "HIGH[0]")
            .replace("LOW[leaf]", "LOW[0]");
        for word in [
            "unsafe",
            "loop",
            "while",
            "for ",
            "unwrap",
            "panic",
            "expect",
            "unreachable",
            " as ",
            " + ",
            " - ",
            " * ",
            " / ",
            " % ",
            "<<",
            ">>",
            "clamp(",
        ] {
            assert!(!code.contains(word), "{}: generated code contains {word:?}", case.name);
        }
        // Every index is a constant: `name[` is followed by digits and `]`.
        let bytes = code.as_bytes();
        for (i, _) in code.match_indices('[') {
            let after_name =
                i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_' || bytes[i - 1] == b']');
            if after_name {
                let inner = &code[i + 1..i + 1 + code[i + 1..].find(']').unwrap()];
                assert!(
                    !inner.is_empty() && inner.bytes().all(|b| b.is_ascii_digit()),
                    "{}: non-constant index [{inner}]",
                    case.name
                );
            }
        }
    }
}
