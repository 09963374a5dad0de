//! The comparison figures: ours and emlearn's code for the same trees on the same cores,
//! measured the same way (see `cortex-m/README.md` for the definitions).
//!
//! Per tree (the reference fixture, the firmware tree) `prepare` writes one case directory per
//! variant (ours: `act`, `act_fixed`; emlearn: float and int16, each also with leaf ids for the
//! decisions; a trivial policy of each kind for the image delta) with its inputs: the threshold
//! probes (every split's `t`, `next_up(t)`, `next_down(t)`, [`PROBE_ROWS`] rows each, the other
//! features uniform over the observation box) and [`BENCH_ROWS`] rows uniform over the box.
//! `report` reads what the harness wrote and the ELF files' symbol tables.

use crate::cases::{Module, case_rs, expected_f32, expected_i32, read_doc, splits, workspace_root};
use crate::words;
use anyhow::{Context, Result, bail};
use dtpo_codegen::synth::SplitMix64;
use dtpo_codegen::{Layout, Options, Precision, generate_file};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ObsEncoding, TreeDocument};
use dtpo_core::tree::{Leaf, LeafKind, Node, TreePolicy};
use serde_json::{Value, json};
use std::path::Path;
use std::process::Command;

pub const PROBE_ROWS: usize = 400;
pub const BENCH_ROWS: usize = 10_000;

/// Pendulum-v1's observation box (cos θ, sin θ, θ̇): both trees are Pendulum policies.
const BOX: [(f32, f32); 3] = [(-1.0, 1.0), (-1.0, 1.0), (-8.0, 8.0)];

/// emlearn's int16 inputs: `x · s_f` rounded, `s_f` the largest power of two that keeps the box
/// inside ±32 767 (2^14 for cos θ and sin θ, 2^11 for θ̇).
const INT16_SCALES: [f64; 3] = [16384.0, 16384.0, 2048.0];

const TREES: [(&str, &str); 2] = [
    ("fixture", "tests/fixtures/trees/reference-dtpoc-seed1.tree.json"),
    ("firmware", "firmware-example/tree.json"),
];

/// Whose code a variant runs.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// dtpo-codegen's, with this layout and rustc opt-level.
    Ours(Layout, &'static str),
    Emlearn,
}

/// What a variant's outputs are good for.
#[derive(Clone, Copy, PartialEq)]
enum Outputs {
    /// The policy's actions: size, instructions, and (ours) decisions.
    Values,
    /// emlearn's comparisons with leaf ids as outputs: the decisions.
    Ids,
    /// A constant: the baseline of the image delta.
    Trivial,
}

/// One build for the figures: its directory, code, input encoding (`f32`, `fixed` for our
/// `act_fixed`, `int16` for emlearn's) and outputs.
#[derive(Clone, Copy)]
struct Variant {
    dir: &'static str,
    kind: Kind,
    input: &'static str,
    outputs: Outputs,
}

const fn v(dir: &'static str, kind: Kind, input: &'static str, outputs: Outputs) -> Variant {
    Variant {
        dir,
        kind,
        input,
        outputs,
    }
}

const DEFAULT: Kind = Kind::Ours(Layout::MinSize, "s");
const SMALL: Kind = Kind::Ours(Layout::MinSize, "z");
/// The layout for the fewest comparisons per call instead (the default before min-size).
const FEWEST_PER_CALL: Kind = Kind::Ours(Layout::MinExpected, "s");

/// In table order, then the ones the table reads from.
const VARIANTS: [Variant; 18] = [
    v("act", DEFAULT, "f32", Outputs::Values),
    v("act_z", SMALL, "f32", Outputs::Values),
    v("act_min_expected", FEWEST_PER_CALL, "f32", Outputs::Values),
    v("emlearn_float", Kind::Emlearn, "f32", Outputs::Values),
    v("act_fixed", DEFAULT, "fixed", Outputs::Values),
    v("act_fixed_z", SMALL, "fixed", Outputs::Values),
    v("act_fixed_min_expected", FEWEST_PER_CALL, "fixed", Outputs::Values),
    v("emlearn_int16", Kind::Emlearn, "int16", Outputs::Values),
    v("emlearn_float_ids", Kind::Emlearn, "f32", Outputs::Ids),
    v("emlearn_int16_ids", Kind::Emlearn, "int16", Outputs::Ids),
    v("act_trivial", DEFAULT, "f32", Outputs::Trivial),
    v("act_fixed_trivial", DEFAULT, "fixed", Outputs::Trivial),
    v("act_z_trivial", SMALL, "f32", Outputs::Trivial),
    v("act_fixed_z_trivial", SMALL, "fixed", Outputs::Trivial),
    v("act_min_expected_trivial", FEWEST_PER_CALL, "f32", Outputs::Trivial),
    v(
        "act_fixed_min_expected_trivial",
        FEWEST_PER_CALL,
        "fixed",
        Outputs::Trivial,
    ),
    v("emlearn_float_trivial", Kind::Emlearn, "f32", Outputs::Trivial),
    v("emlearn_int16_trivial", Kind::Emlearn, "int16", Outputs::Trivial),
];

impl Variant {
    fn suffix(self) -> &'static str {
        if self.input == "f32" { "f32" } else { "fixed" }
    }

    /// The variant whose decisions are this one's (emlearn's id build), and its baseline.
    fn decisions(self) -> String {
        match self.kind {
            Kind::Emlearn => format!("{}_ids", self.dir),
            Kind::Ours(..) => self.dir.to_owned(),
        }
    }

    fn baseline(self) -> String {
        format!("{}_trivial", self.dir)
    }

    fn label(self, frac_bits: u8) -> String {
        let build = match self.kind {
            Kind::Ours(Layout::MinSize, "s") => "",
            Kind::Ours(Layout::MinSize, _) => ", opt-level z",
            Kind::Ours(Layout::MinExpected, "s") => ", `--layout min-expected`",
            Kind::Ours(..) => ", other layout",
            Kind::Emlearn => "",
        };
        match (self.kind, self.input) {
            (Kind::Ours(..), "f32") => format!("ours `act` (f32){build}"),
            (Kind::Ours(..), _) => format!("ours `act_fixed` (Q{}.{frac_bits}){build}", 31 - frac_bits),
            (_, "f32") => "emlearn 0.23.2 inline, float, gcc -Os".to_owned(),
            _ => "emlearn inline, int16 (x·2^14, θ̇·2^11), gcc -Os".to_owned(),
        }
    }
}

fn q16(x: f32, f: usize) -> i16 {
    if x.is_nan() {
        return i16::MAX;
    }
    (f64::from(x) * INT16_SCALES[f])
        .round_ties_even()
        .clamp(-32768.0, 32767.0) as i16
}

fn deq16(q: i16, f: usize) -> f32 {
    (f64::from(q) / INT16_SCALES[f]) as f32
}

/// The tree's format for `act_fixed`: its own, or the generator's default for an `f32` tree.
fn format_of(doc: &TreeDocument) -> FixedPoint {
    match doc.obs_encoding {
        ObsEncoding::Fixed(fp) => fp,
        ObsEncoding::F32 => FixedPoint::default(),
    }
}

/// A one-leaf tree with the same observations and action: the baseline of the image delta.
fn trivial(doc: &TreeDocument) -> Result<TreeDocument> {
    let tree = TreePolicy::new(
        doc.features.len(),
        LeafKind::Continuous { dim: 1 },
        vec![Node::Leaf { leaf: 0 }],
        vec![0.5, 1.0],
    )?;
    let names: Vec<&str> = doc.features.iter().map(String::as_str).collect();
    let mut out = TreeDocument::new(&doc.env, &names, doc.action.clone(), tree);
    out.obs_encoding = doc.obs_encoding;
    Ok(out)
}

/// The tree for `emlearn_c.py`, in preorder, with the leaf ids the interpreter uses.
fn emlearn_tree(doc: &TreeDocument) -> Value {
    let nodes: Vec<Value> = doc
        .tree
        .nodes()
        .iter()
        .map(|n| match *n {
            Node::Split {
                feature,
                threshold,
                left,
                right,
            } => json!({"feature": feature, "threshold": f64::from(threshold), "left": left, "right": right}),
            Node::Leaf { leaf } => {
                let Some(Leaf::Continuous { mean, .. }) = doc.tree.leaf_by_id(leaf as usize) else {
                    unreachable!("both trees have continuous leaves")
                };
                json!({"leaf": leaf, "value": f64::from(mean[0])})
            }
        })
        .collect();
    json!({"n_features": doc.features.len(), "int16_scales": INT16_SCALES, "nodes": nodes})
}

fn uniform_row(rng: &mut SplitMix64) -> [f32; 3] {
    BOX.map(|(lo, hi)| rng.uniform(lo, hi))
}

pub fn prepare(dir: &Path) -> Result<()> {
    let root = workspace_root();
    for (name, rel) in TREES {
        let tree_dir = dir.join(name);
        std::fs::create_dir_all(&tree_dir)?;
        let bytes = std::fs::read(root.join(rel)).with_context(|| rel.to_owned())?;
        let doc = read_doc(&root.join(rel))?;
        if doc.features.len() != BOX.len() || doc.env != "Pendulum-v1" {
            bail!("{rel}: the figures are for Pendulum-v1 trees");
        }
        std::fs::write(tree_dir.join("tree.json"), &bytes)?;
        let options = |layout| Options {
            precision: Some(Precision::Both),
            layout,
            ..Options::default()
        };
        let trivial_json = trivial(&doc)?.to_json();
        std::fs::write(
            tree_dir.join("emlearn-tree.json"),
            serde_json::to_string(&emlearn_tree(&doc))?,
        )?;
        let fp = format_of(&doc);
        // The probes and the bench rows, as f32; each variant gets them in its own encoding.
        let mut rng = SplitMix64::new(0x5eed_f16e);
        let mut probes = Vec::new();
        for (f, t) in splits(&doc) {
            for v in [t, t.next_up(), t.next_down()] {
                for _ in 0..PROBE_ROWS {
                    let mut row = uniform_row(&mut rng);
                    row[f] = v;
                    probes.push(row);
                }
            }
        }
        let bench: Vec<[f32; 3]> = (0..BENCH_ROWS).map(|_| uniform_row(&mut rng)).collect();
        let encode = |rows: &[[f32; 3]], input: &str| -> Vec<u32> {
            rows.iter()
                .flat_map(|r| {
                    (0..3).map(move |f| match input {
                        "f32" => r[f].to_bits(),
                        "fixed" => fp.quantize(r[f]) as u32,
                        _ => i32::from(q16(r[f], f)) as u32,
                    })
                })
                .collect()
        };
        words::write(&tree_dir.join("probes.f32"), &encode(&probes, "f32"))?;
        for variant in VARIANTS {
            let vdir = tree_dir.join(variant.dir);
            std::fs::create_dir_all(&vdir)?;
            let suffix = variant.suffix();
            let encoded = |rows: &[[f32; 3]]| encode(rows, variant.input);
            if variant.outputs != Outputs::Ids {
                words::write(&vdir.join(format!("bench_{suffix}.in")), &encoded(&bench))?;
            }
            if variant.outputs == Outputs::Ids || (variant.kind != Kind::Emlearn && variant.outputs == Outputs::Values)
            {
                words::write(&vdir.join(format!("probe_{suffix}.in")), &encoded(&probes))?;
            }
            let case = match variant.kind {
                Kind::Ours(layout, opt) => {
                    let code = if variant.outputs == Outputs::Trivial {
                        generate_file("trivial.tree.json", trivial_json.as_bytes(), &options(layout))?
                    } else {
                        generate_file(rel, &bytes, &options(layout))?
                    };
                    std::fs::write(vdir.join("policy.rs"), &code)?;
                    // Every crate of this image, the harness too, at this opt-level.
                    std::fs::write(vdir.join("rustc-flags"), format!("-C opt-level={opt}\n"))?;
                    let mut m = Module::parse(variant.dir, &code)?;
                    // One function per image, so that the image delta is that function's alone.
                    if variant.input == "f32" {
                        m.act_fixed = None;
                    } else {
                        m.act = None;
                    }
                    case_rs(&m)
                }
                Kind::Emlearn => {
                    let (c_type, rust_type, slot) = if variant.input == "f32" {
                        ("float", "f32", "ACT")
                    } else {
                        ("int16_t", "i16", "ACT_FIXED")
                    };
                    let model = match variant.outputs {
                        Outputs::Trivial => "-DDTPO_EM_TRIVIAL".to_owned(),
                        Outputs::Values => format!("-DEMLEARN_MODEL=\"{}.h\"", variant.input.replace("f32", "float")),
                        Outputs::Ids => {
                            format!("-DEMLEARN_MODEL=\"{}_ids.h\"", variant.input.replace("f32", "float"))
                        }
                    };
                    std::fs::write(vdir.join("c-flags"), format!("-DFEATURE_T={c_type} {model}\n"))?;
                    emlearn_case_rs(rust_type, slot)
                }
            };
            std::fs::write(vdir.join("case.rs"), case)?;
        }
        println!(
            "{name}: {} probe rows ({} splits × 3 × {PROBE_ROWS}), {BENCH_ROWS} bench rows",
            probes.len(),
            splits(&doc).len()
        );
    }
    Ok(())
}

/// `case.rs` for emlearn's model function (`dtpo_em_predict`, from `emlearn_shim.c`), called as
/// emlearn generates it, in slot `ACT` (float features) or `ACT_FIXED` (int16 features); it
/// returns a float either way.
fn emlearn_case_rs(rust_type: &str, slot: &str) -> String {
    let other = if slot == "ACT" { "ACT_FIXED" } else { "ACT" };
    let (f_in, q_in) = if slot == "ACT" {
        (rust_type, "i32")
    } else {
        ("f32", rust_type)
    };
    let (f_out, q_out) = if slot == "ACT" { ("f32", "i32") } else { ("f32", "f32") };
    let arg = if slot == "ACT" { "FIn" } else { "QIn" };
    let out = if slot == "ACT" { "FOut" } else { "QOut" };
    format!(
        "// Written by `cargo run -p dtpo-tests --example cortex_m`: emlearn's generated C behind one function.\n\
         pub const OBS_DIM: usize = 3;\npub const ACT_DIM: usize = 1;\n\
         pub type FIn = {f_in};\npub type FOut = {f_out};\npub type QIn = {q_in};\npub type QOut = {q_out};\n\
         extern \"C\" {{\n    fn dtpo_em_predict(features: *const {rust_type}, features_length: i32) -> f32;\n}}\n\
         fn act(obs: &[{arg}; OBS_DIM]) -> [{out}; ACT_DIM] {{\n    \
         // SAFETY: emlearn's model reads `features_length` = OBS_DIM features and nothing else.\n    \
         [unsafe {{ dtpo_em_predict(obs.as_ptr(), OBS_DIM as i32) }}]\n}}\n\
         pub const {slot}: Option<fn(&[{arg}; OBS_DIM]) -> [{out}; ACT_DIM]> = Some(act);\n\
         pub const {other}: Option<fn(&[{other_arg}; OBS_DIM]) -> [{other_out}; ACT_DIM]> = None;\n\
         pub const ACT_INDEX: Option<fn(&[FIn; OBS_DIM]) -> usize> = None;\n\
         pub const ACT_INDEX_FIXED: Option<fn(&[QIn; OBS_DIM]) -> usize> = None;\n",
        other_arg = if slot == "ACT" { "QIn" } else { "FIn" },
        other_out = if slot == "ACT" { "QOut" } else { "FOut" },
    )
}

/// What `nm` and `size` say about a harness image.
struct Image {
    /// Bytes of the policy's own symbols (code and the constants in its literal pools).
    function: u64,
    /// `.text` + `.data` of the whole image (what goes into flash).
    image: u64,
}

fn image(elf: &Path, kind: &str) -> Result<Image> {
    let run = |tool: &str, args: &[&str]| -> Result<String> {
        let out = Command::new(tool)
            .args(args)
            .arg(elf)
            .output()
            .with_context(|| format!("cannot run {tool}"))?;
        if !out.status.success() {
            bail!("{tool} {}: {}", elf.display(), String::from_utf8_lossy(&out.stderr));
        }
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    };
    let prefix = if kind == "ours" { "policy::" } else { "dtpo_em" };
    let mut function = 0;
    for line in run("arm-none-eabi-nm", &["-C", "-S", "--size-sort"])?.lines() {
        let mut parts = line.splitn(4, ' ');
        let (_, size, _, name) = (parts.next(), parts.next(), parts.next(), parts.next().unwrap_or(""));
        if name.starts_with(prefix) {
            function += u64::from_str_radix(size.unwrap_or("0"), 16)?;
        }
    }
    let size = run("arm-none-eabi-size", &["-B"])?;
    let fields: Vec<u64> = size
        .lines()
        .nth(1)
        .unwrap_or("")
        .split_whitespace()
        .take(2)
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    if fields.len() != 2 {
        bail!("{}: unexpected `size` output: {size}", elf.display());
    }
    Ok(Image {
        function,
        image: fields[0] + fields[1],
    })
}

/// SysTick ticks per instruction under `-icount shift=8` (scripts/cortex-m.sh): every
/// instruction advances virtual time by 2^8 ns, and SysTick counts the board's processor clock
/// (16 MHz on the microbit, 25 MHz on the MPS2).
fn ticks_per_instruction(core: &str) -> f64 {
    let hz = if core == "m0" { 16e6 } else { 25e6 };
    256e-9 * hz
}

/// Instructions per call from the SysTick ticks (the empty measurement subtracted): mean, min,
/// max. Checks first that 64 more `nop`s measure as 64 instructions (± 2), which they do only
/// when the run had the right `-icount`.
fn instructions(core: &str, run_dir: &Path, suffix: &str) -> Result<(f64, f64, f64)> {
    let calib = words::read(&run_dir.join("calib.ticks"))?;
    let [empty, n64, n128] = calib[..] else {
        bail!("{}: calib.ticks: expected 3 counts", run_dir.display())
    };
    let per = ticks_per_instruction(core);
    let nops = f64::from(n128.wrapping_sub(n64)) / per;
    if (nops - 64.0).abs() > 2.0 {
        bail!(
            "{}: 64 nops measure as {nops:.1} instructions: not run with -icount shift=8?",
            run_dir.display()
        );
    }
    let ticks = words::read(&run_dir.join(format!("bench_{suffix}.ticks")))?;
    if ticks.is_empty() {
        bail!("{}: no bench ticks", run_dir.display());
    }
    let calls: Vec<f64> = ticks.iter().map(|t| f64::from(t.wrapping_sub(empty)) / per).collect();
    let mean = calls.iter().sum::<f64>() / calls.len() as f64;
    let min = calls.iter().copied().fold(f64::INFINITY, f64::min);
    let max = calls.iter().copied().fold(0.0, f64::max);
    Ok((mean, min, max))
}

/// Wrong decisions at the probes: against the interpreter on the function's own input (the
/// dequantized integer for the integer functions), and on the unquantized probe.
fn wrong_decisions(tree_dir: &Path, variant: Variant, run_dir: &Path) -> Result<(usize, usize, usize)> {
    let doc = read_doc(&tree_dir.join("tree.json"))?;
    let fp = format_of(&doc);
    let suffix = variant.suffix();
    let x_words = words::read(&tree_dir.join("probes.f32"))?;
    let q_words = words::read(&tree_dir.join(variant.dir).join(format!("probe_{suffix}.in")))?;
    let out = words::read(&run_dir.join(format!("probe_{suffix}.out")))?;
    if out.len() * 3 != x_words.len() {
        bail!(
            "{}: probe_{suffix}.out: {} rows for {} probes",
            run_dir.display(),
            out.len(),
            x_words.len() / 3
        );
    }
    let (mut own, mut raw) = (0, 0);
    for ((x, q), got) in x_words.chunks_exact(3).zip(q_words.chunks_exact(3)).zip(&out) {
        let x = words::f32s(x);
        let leaf_raw = doc.tree.leaf_id(&x)?;
        let (right_own, right_raw) = match (variant.input, variant.outputs) {
            ("f32", Outputs::Values) => {
                let want = expected_f32(&doc, false, &x)[0];
                (want == *got, want == *got)
            }
            ("fixed", Outputs::Values) => {
                let want = expected_i32(&doc, fp, false, &words::i32s(q))[0];
                let raw = f32::from_bits(expected_f32(&doc, false, &x)[0]);
                (want == *got, fp.quantize(raw) as u32 == *got)
            }
            // The id builds return the interpreter's leaf id as a float.
            ("f32", Outputs::Ids) => {
                let id = f32::from_bits(*got);
                (id == leaf_raw as f32, id == leaf_raw as f32)
            }
            ("int16", Outputs::Ids) => {
                let deq: Vec<f32> = q.iter().enumerate().map(|(f, w)| deq16(*w as i32 as i16, f)).collect();
                let id = f32::from_bits(*got);
                (id == doc.tree.leaf_id(&deq)? as f32, id == leaf_raw as f32)
            }
            _ => bail!("{}: no decisions to count", variant.dir),
        };
        own += usize::from(!right_own);
        raw += usize::from(!right_raw);
    }
    Ok((own, raw, out.len()))
}

fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push('\u{202f}');
        }
        out.push(c);
    }
    out
}

/// "a / b", or just "a" when both cores agree.
fn both(m0: &str, m4f: &str) -> String {
    if m0 == m4f {
        m0.to_owned()
    } else {
        format!("{m0} / {m4f}")
    }
}

pub fn report(dir: &Path) -> Result<()> {
    println!(
        "| tree | code | function bytes, M0 / M4F | image Δ, M0 / M4F | instructions per call, M0 / M4F: mean (min–max) \
         | wrong decisions at the threshold probes |"
    );
    println!("|---|---|---:|---:|---:|---:|");
    for (tree, _) in TREES {
        let tree_dir = dir.join(tree);
        let frac_bits = format_of(&read_doc(&tree_dir.join("tree.json"))?).frac_bits();
        for variant in VARIANTS.iter().filter(|v| v.outputs == Outputs::Values) {
            let kind = if variant.kind == Kind::Emlearn {
                "emlearn"
            } else {
                "ours"
            };
            let mut cells: [Vec<String>; 4] = Default::default();
            for core in ["m0", "m4f"] {
                let run = |v: &str| dir.join(core).join(tree).join(v);
                let this = image(&run(variant.dir).join("harness.elf"), kind)?;
                let base = image(&run(&variant.baseline()).join("harness.elf"), kind)?;
                let (mean, min, max) = instructions(core, &run(variant.dir), variant.suffix())?;
                let decisions = VARIANTS
                    .iter()
                    .find(|v| v.dir == variant.decisions())
                    .copied()
                    .unwrap_or(*variant);
                let (own, raw, n) = wrong_decisions(&tree_dir, decisions, &run(decisions.dir))?;
                cells[0].push(this.function.to_string());
                cells[1].push((this.image as i64 - base.image as i64).to_string());
                cells[2].push(format!("{mean:.1} ({min:.0}–{max:.0})"));
                // Integer functions: also against the f32 tree on the unquantized probe, which
                // counts what the input quantization itself changes.
                let quantized = if variant.input == "f32" {
                    String::new()
                } else {
                    format!(" ({} on the unquantized probe)", thousands(raw))
                };
                cells[3].push(format!("{} of {}{quantized}", thousands(own), thousands(n)));
            }
            println!(
                "| {tree} | {} | {} | {} | {} / {} | {} |",
                variant.label(frac_bits),
                both(&cells[0][0], &cells[0][1]),
                both(&cells[1][0], &cells[1][1]),
                cells[2][0],
                cells[2][1],
                both(&cells[3][0], &cells[3][1]),
            );
        }
    }
    // What a call costs with nothing in it: the floor under every instruction count above.
    let mut floor = Vec::new();
    for core in ["m0", "m4f"] {
        for v in [
            "act_trivial",
            "act_fixed_trivial",
            "emlearn_float_trivial",
            "emlearn_int16_trivial",
        ] {
            let (mean, ..) = instructions(
                core,
                &dir.join(core).join(TREES[0].0).join(v),
                if v.contains("float") || v == "act_trivial" {
                    "f32"
                } else {
                    "fixed"
                },
            )?;
            floor.push(format!("{core} {v} {mean:.1}"));
        }
    }
    println!(
        "\nA policy returning a constant measures (instructions per call): {}",
        floor.join(", ")
    );
    Ok(())
}
