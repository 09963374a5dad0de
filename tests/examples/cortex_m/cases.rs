//! The equivalence checks: which trees, which inputs, and what the interpreter says.
//!
//! The trees are the codegen tests' own (the tree.json and generated module of every case
//! `tests/build.rs` writes, read from this package's OUT_DIR, so that the cores run exactly the
//! corpus the host tests run) plus the firmware's checked-in tree and policy. The inputs follow
//! `tests/tests/codegen.rs`: every threshold, `next_up` and `next_down` of it, and the special
//! values (±0, NaN, ±∞, extremes, subnormals) on every feature with the other features drawn
//! at random, then [`RANDOM_INPUTS`] mixed rows; integer functions get each integer threshold ±1,
//! the quantized threshold neighbours and `i32` extremes the same way.

use crate::words;
use anyhow::{Context, Result, bail};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ReadOptions, TreeActions, TreeDocument, read_tree_json};
use dtpo_core::tree::{Leaf, Node};
use dtpo_tests::inputs::{
    SPECIAL_F32, SPECIAL_I32, for_each_row, pick_f32, pick_i32, threshold_probes, threshold_probes_fixed,
};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Random rows per function, on top of the probes.
pub const RANDOM_INPUTS: usize = 100_000;

/// Where `tests/build.rs` wrote the codegen corpus.
const CORPUS_DIR: &str = env!("OUT_DIR");

pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// What a generated module offers, read from its code: the function names by signature,
/// `FRAC_BITS`, and whether it was generated with `--clamp` (its regenerate command says so).
#[derive(Debug)]
pub struct Module {
    pub act: Option<String>,
    pub act_index: Option<String>,
    pub act_fixed: Option<String>,
    pub act_index_fixed: Option<String>,
    pub frac_bits: Option<u8>,
    pub clamp: bool,
}

impl Module {
    pub fn parse(name: &str, code: &str) -> Result<Module> {
        let mut m = Module {
            act: None,
            act_index: None,
            act_fixed: None,
            act_index_fixed: None,
            frac_bits: None,
            clamp: false,
        };
        for line in code.lines() {
            if let Some(rest) = line.strip_prefix("pub fn ") {
                let Some((fn_name, signature)) = rest.split_once('(') else {
                    continue;
                };
                let slot = match (signature.starts_with("obs: &[f32;"), signature.contains("-> usize")) {
                    (true, false) => &mut m.act,
                    (true, true) => &mut m.act_index,
                    (false, false) => &mut m.act_fixed,
                    (false, true) => &mut m.act_index_fixed,
                };
                *slot = Some(fn_name.to_owned());
            } else if let Some(bits) = line.strip_prefix("pub const FRAC_BITS: u32 = ") {
                let bits = bits
                    .trim_end_matches(';')
                    .parse()
                    .with_context(|| format!("{name}: FRAC_BITS"))?;
                m.frac_bits = Some(bits);
            }
        }
        // The second header line is the command that regenerates the file.
        m.clamp = code
            .lines()
            .nth(1)
            .is_some_and(|l| l.split_whitespace().any(|w| w == "--clamp"));
        if m.act.is_none() && m.act_fixed.is_none() {
            bail!("{name}: no act or act_fixed function in the generated code");
        }
        if m.act_fixed.is_some() != m.frac_bits.is_some() {
            bail!("{name}: fixed-point functions without FRAC_BITS (or the other way round)");
        }
        Ok(m)
    }
}

/// The `case.rs` the harness includes: the dimensions, the word types, and each function as an
/// `Option` of a function pointer (`None` when the module has no such function).
pub fn case_rs(m: &Module) -> String {
    let f = |name: &Option<String>| match name {
        Some(n) => format!("Some(policy::{n})"),
        None => "None".to_owned(),
    };
    format!(
        "// Written by `cargo run -p dtpo-tests --example cortex_m`: the functions of the policy crate.\n\
         pub const OBS_DIM: usize = policy::OBS_DIM;\n\
         pub const ACT_DIM: usize = policy::ACT_DIM;\n\
         pub type FIn = f32;\npub type FOut = f32;\npub type QIn = i32;\npub type QOut = i32;\n\
         pub const ACT: Option<fn(&[FIn; OBS_DIM]) -> [FOut; ACT_DIM]> = {};\n\
         pub const ACT_INDEX: Option<fn(&[FIn; OBS_DIM]) -> usize> = {};\n\
         pub const ACT_FIXED: Option<fn(&[QIn; OBS_DIM]) -> [QOut; ACT_DIM]> = {};\n\
         pub const ACT_INDEX_FIXED: Option<fn(&[QIn; OBS_DIM]) -> usize> = {};\n",
        f(&m.act),
        f(&m.act_index),
        f(&m.act_fixed),
        f(&m.act_index_fixed),
    )
}

pub fn read_doc(path: &Path) -> Result<TreeDocument> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    read_tree_json(&bytes, ReadOptions { strict: false }).with_context(|| path.display().to_string())
}

/// Every split's (feature, threshold).
pub fn splits(doc: &TreeDocument) -> Vec<(usize, f32)> {
    doc.tree
        .nodes()
        .iter()
        .filter_map(|n| match *n {
            Node::Split { feature, threshold, .. } => Some((feature as usize, threshold)),
            Node::Leaf { .. } => None,
        })
        .collect()
}

/// Threshold probes and random rows for the `f32` functions, as in `tests/tests/codegen.rs`.
fn inputs_f32(doc: &TreeDocument, seed: u64) -> Vec<u32> {
    let probes = threshold_probes(doc);
    let mut out = Vec::new();
    for_each_row(
        &probes,
        &SPECIAL_F32,
        RANDOM_INPUTS,
        seed,
        |rng, f| pick_f32(rng, &probes[f]),
        |row| out.extend(row.iter().map(|x| x.to_bits())),
    );
    out
}

/// Integer threshold ±1, quantized threshold neighbours, `i32` extremes, then random rows.
fn inputs_i32(doc: &TreeDocument, fp: FixedPoint, seed: u64) -> Vec<u32> {
    let probes = threshold_probes_fixed(doc, fp);
    let mut out = Vec::new();
    for_each_row(
        &probes,
        &SPECIAL_I32,
        RANDOM_INPUTS,
        seed,
        |rng, f| pick_i32(rng, &probes[f], fp),
        |row| out.extend(row.iter().map(|q| *q as u32)),
    );
    out
}

/// The interpreter's answer for an `f32` row, as the harness writes it: the output words, then
/// the action index for a discrete tree.
pub fn expected_f32(doc: &TreeDocument, clamp: bool, obs: &[f32]) -> Vec<u32> {
    let tree = &doc.tree;
    let leaf = tree.leaf_id(obs).expect("the row has OBS_DIM values");
    match (tree.leaf_by_id(leaf).expect("a leaf id from leaf_id"), &doc.action) {
        (Leaf::Continuous { mean, .. }, TreeActions::Continuous { low, high }) => (0..mean.len())
            .map(|d| {
                if clamp {
                    mean[d].max(low[d]).min(high[d])
                } else {
                    mean[d]
                }
                .to_bits()
            })
            .collect(),
        (Leaf::Discrete { action, .. }, TreeActions::Discrete { values }) => {
            let mut out: Vec<u32> = values[action].iter().map(|v| v.to_bits()).collect();
            out.push(action as u32);
            out
        }
        _ => unreachable!("the reader checks that leaves and action space agree"),
    }
}

/// The interpreter's answer for a quantized row (`leaf_id_fixed`), as the harness writes it.
pub fn expected_i32(doc: &TreeDocument, fp: FixedPoint, clamp: bool, q: &[i32]) -> Vec<u32> {
    let tree = &doc.tree;
    let leaf = tree.leaf_id_fixed(q, fp).expect("the row has OBS_DIM values");
    match (
        tree.leaf_by_id(leaf).expect("a leaf id from leaf_id_fixed"),
        &doc.action,
    ) {
        (Leaf::Continuous { mean, .. }, TreeActions::Continuous { low, high }) => (0..mean.len())
            .map(|d| {
                let v = fp.quantize(mean[d]);
                (if clamp {
                    v.max(fp.quantize(low[d])).min(fp.quantize(high[d]))
                } else {
                    v
                }) as u32
            })
            .collect(),
        (Leaf::Discrete { action, .. }, TreeActions::Discrete { values }) => {
            let mut out: Vec<u32> = values[action].iter().map(|v| fp.quantize(*v) as u32).collect();
            out.push(action as u32);
            out
        }
        _ => unreachable!("the reader checks that leaves and action space agree"),
    }
}

/// One case directory: the tree, the generated code, `case.rs`, `case.json` and the inputs.
fn write_case(dir: &Path, name: &str, tree_json: &[u8], code: &str) -> Result<String> {
    let doc = read_tree_json(tree_json, ReadOptions { strict: false }).with_context(|| format!("{name}: tree.json"))?;
    let m = Module::parse(name, code)?;
    std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    std::fs::write(dir.join("tree.json"), tree_json)?;
    std::fs::write(dir.join("policy.rs"), code)?;
    std::fs::write(dir.join("case.rs"), case_rs(&m))?;
    let seed = name.bytes().fold(0x9e37_79b9_7f4a_7c15u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    let mut rows = json!({});
    if m.act.is_some() {
        let words = inputs_f32(&doc, seed);
        rows["act"] = json!(words.len() / doc.features.len());
        words::write(&dir.join("check_f32.in"), &words)?;
    }
    if let Some(bits) = m.frac_bits {
        let fp = FixedPoint::new(bits).with_context(|| format!("{name}: FRAC_BITS {bits}"))?;
        let words = inputs_i32(&doc, fp, seed ^ 1);
        rows["act_fixed"] = json!(words.len() / doc.features.len());
        words::write(&dir.join("check_fixed.in"), &words)?;
    }
    let info = json!({
        "name": name,
        "frac_bits": m.frac_bits,
        "clamp": m.clamp,
        "act": m.act, "act_index": m.act_index, "act_fixed": m.act_fixed, "act_index_fixed": m.act_index_fixed,
        "rows": rows,
    });
    std::fs::write(dir.join("case.json"), serde_json::to_string_pretty(&info)?)?;
    let mut line = format!("{name}: {} leaves", doc.tree.n_leaves());
    for (f, r) in rows.as_object().into_iter().flatten() {
        let _ = write!(line, ", {f} {r} inputs");
    }
    Ok(line)
}

/// The cases: the codegen corpus (every `NAME.tree.json` + `NAME.rs` pair in OUT_DIR) and the
/// firmware's checked-in tree and policy, as `(name, tree.json bytes, code)`.
fn corpus() -> Result<Vec<(String, Vec<u8>, String)>> {
    let dir = Path::new(CORPUS_DIR);
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: the codegen corpus (built by tests/build.rs)", dir.display()))?
        .filter_map(|e| {
            e.ok()?
                .file_name()
                .to_str()?
                .strip_suffix(".tree.json")
                .map(str::to_owned)
        })
        .collect();
    names.sort();
    if names.len() < 10 {
        bail!(
            "{}: only {} trees; is this tests/build.rs's OUT_DIR?",
            dir.display(),
            names.len()
        );
    }
    let mut out = Vec::new();
    for name in names {
        let json_path = dir.join(format!("{name}.tree.json"));
        let code_path = dir.join(format!("{name}.rs"));
        let json = std::fs::read(&json_path).with_context(|| json_path.display().to_string())?;
        let code = std::fs::read_to_string(&code_path).with_context(|| code_path.display().to_string())?;
        out.push((name, json, code));
    }
    let root = workspace_root();
    let tree = root.join("firmware-example/tree.json");
    let policy = root.join("firmware-example/src/policy.rs");
    out.push((
        "firmware".to_owned(),
        std::fs::read(&tree).with_context(|| tree.display().to_string())?,
        std::fs::read_to_string(&policy).with_context(|| policy.display().to_string())?,
    ));
    Ok(out)
}

pub fn prepare_checks(dir: &Path) -> Result<()> {
    for (name, json, code) in corpus()? {
        println!("{}", write_case(&dir.join(&name), &name, &json, &code)?);
    }
    Ok(())
}

/// How an input row is shown in an error: each feature's name, value and bits.
fn show_row<T: std::fmt::Debug>(doc: &TreeDocument, row: &[T], words: &[u32]) -> String {
    let parts: Vec<String> = row
        .iter()
        .zip(words)
        .enumerate()
        .map(|(f, (v, w))| format!("{}={v:?} (0x{w:08x})", doc.features.get(f).map_or("?", String::as_str)))
        .collect();
    format!("[{}]", parts.join(", "))
}

/// Compares one function's outputs with `expected` row by row; returns the rows compared, or an
/// error naming the first differing inputs.
fn compare_function(
    doc: &TreeDocument,
    label: &str,
    function: &str,
    input: &Path,
    output: &Path,
    expected: impl Fn(&[u32]) -> (Vec<u32>, String),
) -> Result<usize> {
    let n = doc.features.len();
    let ins = words::read(input)?;
    let outs = words::read(output)?;
    let in_rows = ins.len() / n;
    if in_rows == 0 || outs.len() % in_rows != 0 {
        bail!(
            "{label}: {function}: {} has {} words for {in_rows} inputs (did the run stop early?)",
            output.display(),
            outs.len()
        );
    }
    let width = outs.len() / in_rows;
    let mut wrong = 0usize;
    let mut shown = Vec::new();
    for (i, (row, got)) in words::rows(input, &ins, n)?
        .zip(words::rows(output, &outs, width)?)
        .enumerate()
    {
        let (want, shown_row) = expected(row);
        if want.as_slice() != got {
            wrong += 1;
            if shown.len() < 5 {
                shown.push(format!(
                    "  input #{i} {shown_row}: device {got:08x?}, interpreter {want:08x?}"
                ));
            }
        }
    }
    if wrong > 0 {
        bail!(
            "{label}: {function}: {wrong} of {in_rows} inputs differ from dtpo-core's interpreter \
             (inputs in {}, outputs in {}):\n{}",
            input.display(),
            output.display(),
            shown.join("\n")
        );
    }
    Ok(in_rows)
}

pub fn compare(case_dir: &Path, run_dir: &Path, label: &str) -> Result<()> {
    let info: Value = serde_json::from_slice(
        &std::fs::read(case_dir.join("case.json")).with_context(|| format!("{}: case.json", case_dir.display()))?,
    )?;
    let doc = read_doc(&case_dir.join("tree.json"))?;
    let clamp = info["clamp"].as_bool().unwrap_or(false);
    let mut summary = Vec::new();
    if let Some(act) = info["act"].as_str() {
        let rows = compare_function(
            &doc,
            label,
            act,
            &case_dir.join("check_f32.in"),
            &run_dir.join("check_f32.out"),
            |row| {
                let obs = words::f32s(row);
                (expected_f32(&doc, clamp, &obs), show_row(&doc, &obs, row))
            },
        )?;
        summary.push(format!("{act} {rows}"));
    }
    if let (Some(act), Some(bits)) = (info["act_fixed"].as_str(), info["frac_bits"].as_u64()) {
        let fp = FixedPoint::new(bits as u8).with_context(|| format!("{label}: frac_bits {bits}"))?;
        let rows = compare_function(
            &doc,
            label,
            act,
            &case_dir.join("check_fixed.in"),
            &run_dir.join("check_fixed.out"),
            |row| {
                let q = words::i32s(row);
                (expected_i32(&doc, fp, clamp, &q), show_row(&doc, &q, row))
            },
        )?;
        summary.push(format!("{act} {rows}"));
    }
    println!(
        "{label}: bit-identical to the interpreter ({} inputs)",
        summary.join(", ")
    );
    Ok(())
}
