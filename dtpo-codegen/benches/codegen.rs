//! `cargo bench -p dtpo-codegen`: codegen time, and for the reference fixture (32 leaves,
//! depth 10) and a 256-leaf random tree the generated functions' code + constant bytes, cost per
//! call (ns, and instructions from callgrind) and wrong decisions at thresholds. Prints a table.
//!
//! The generated code is compiled by rustc (`-C opt-level=3 -C panic=abort -C codegen-units=1`):
//! sizes come from the policy compiled alone as a `#![no_std]` library object (`size -A`: its
//! `.text.*` and `.rodata*` sections), cost from a small driver binary that calls the policy
//! through one `#[inline(never)]` function on N inputs drawn uniformly from the observation box
//! [-1,1]×[-1,1]×[-8,8] (the fixture) or [-8,8]³ (the random tree, whose thresholds span that).
//! Instructions per call are callgrind's count inside that function (call, body and return) over
//! N calls; the whole-program difference between N and 0 inputs, divided by N, is printed too (it
//! adds the driver's loop). The fixture is measured with the defaults (min-size layout, code
//! for size) and, for comparison, with `--code speed` and with `--code speed --layout
//! min-expected` (the fastest on x86-64); the random tree's environment has no known observation
//! box, so it keeps its trained layout. Needs rustc and `size` on PATH; valgrind is
//! optional.

use dtpo_codegen::synth::{RandomTree, SplitMix64, random_tree};
use dtpo_codegen::{Code, Layout, Options, Precision, generate};
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::{ReadOptions, TreeDocument, read_tree_json};
use dtpo_core::tree::{Leaf, Node};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// Calls per callgrind run.
const CALLGRIND_CALLS: usize = 100_000;
/// Random inputs per (split, probe) for the threshold check, as in the fixtures README.
const PROBES_PER_THRESHOLD: usize = 400;

fn fixture() -> TreeDocument {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/trees/reference-dtpoc-seed1.tree.json");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    read_tree_json(&bytes, ReadOptions::default()).unwrap()
}

fn random(leaves: usize) -> TreeDocument {
    random_tree(&RandomTree {
        seed: 42,
        leaves,
        ..RandomTree::default()
    })
}

fn options(precision: Precision, layout: Layout, code: Code) -> Options {
    Options {
        precision: Some(precision),
        layout,
        code,
        ..Options::default()
    }
}

/// Median wall time of `generate`, in microseconds.
fn codegen_micros(doc: &TreeDocument, layout: Layout) -> f64 {
    let opts = options(Precision::Both, layout, Code::Size);
    let reps = if doc.tree.n_leaves() > 1000 { 15 } else { 200 };
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            let code = generate(doc, &opts).unwrap();
            std::hint::black_box(code);
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[reps / 2]
}

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn rustc(dir: &Path, args: &[&str]) {
    let mut cmd = Command::new("rustc");
    cmd.current_dir(dir)
        .args([
            "--edition",
            "2024",
            "-C",
            "opt-level=3",
            "-C",
            "panic=abort",
            "-C",
            "codegen-units=1",
        ])
        .args(args);
    run(&mut cmd);
}

/// Code and constant bytes of the policy compiled alone.
fn object_size(dir: &Path, module: &str) -> (usize, usize) {
    let lib = format!("{module}_lib.rs");
    std::fs::write(dir.join(&lib), format!("#![no_std]\ninclude!(\"{module}.rs\");\n")).unwrap();
    rustc(
        dir,
        &["--crate-type=lib", "--emit=obj", "-o", &format!("{module}.o"), &lib],
    );
    let table = run(Command::new("size").arg("-A").arg(dir.join(format!("{module}.o"))));
    let (mut code, mut data) = (0, 0);
    for line in table.lines() {
        let mut cols = line.split_whitespace();
        let (Some(name), Some(size)) = (cols.next(), cols.next().and_then(|s| s.parse::<usize>().ok())) else {
            continue;
        };
        if name.starts_with(".text") {
            code += size;
        } else if name.starts_with(".rodata") || name.starts_with(".data") {
            data += size;
        }
    }
    (code, data)
}

/// The driver: `run FILE` (callgrind), `time FILE` (prints ns per call), `eval FILE OUT`.
fn driver_source(module: &str, fn_name: &str, ty: &str) -> String {
    format!(
        r#"mod policy {{
    include!("{module}.rs");
}}
use std::hint::black_box;
type T = {ty};

#[unsafe(no_mangle)]
#[inline(never)]
pub fn dtpo_bench_call(obs: &[T; policy::OBS_DIM]) -> [T; policy::ACT_DIM] {{
    policy::{fn_name}(obs)
}}

fn main() {{
    let args: Vec<String> = std::env::args().collect();
    let bytes = std::fs::read(&args[2]).unwrap();
    let inputs: Vec<[T; policy::OBS_DIM]> = bytes
        .chunks_exact(4 * policy::OBS_DIM)
        .map(|c| core::array::from_fn(|i| T::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap())))
        .collect();
    match args[1].as_str() {{
        "run" => {{
            let mut acc = 0u32;
            for obs in &inputs {{
                acc ^= dtpo_bench_call(black_box(obs))[0].to_bits_u32();
            }}
            println!("{{acc}}");
        }}
        "time" => {{
            let reps = 20_000_000 / inputs.len().max(1);
            let start = std::time::Instant::now();
            for _ in 0..reps {{
                for obs in &inputs {{
                    black_box(dtpo_bench_call(black_box(obs)));
                }}
            }}
            let calls = (reps * inputs.len()) as f64;
            println!("{{:.3}}", start.elapsed().as_secs_f64() * 1e9 / calls);
        }}
        _ => {{
            let mut out = Vec::new();
            for obs in &inputs {{
                for v in dtpo_bench_call(obs) {{
                    out.extend_from_slice(&v.to_le_bytes());
                }}
            }}
            std::fs::write(&args[3], out).unwrap();
        }}
    }}
}}

trait Bits {{
    fn to_bits_u32(self) -> u32;
}}
impl Bits for f32 {{
    fn to_bits_u32(self) -> u32 {{
        self.to_bits()
    }}
}}
impl Bits for i32 {{
    fn to_bits_u32(self) -> u32 {{
        self as u32
    }}
}}
"#
    )
}

fn write_inputs(path: &Path, values: impl Iterator<Item = [u8; 4]>) {
    let bytes: Vec<u8> = values.flatten().collect();
    std::fs::write(path, bytes).unwrap();
}

/// Callgrind's instruction count (`summary:` line), optionally only inside the bench function.
fn callgrind(dir: &Path, exe: &Path, inputs: &Path, toggle: bool) -> Option<u64> {
    let out = dir.join("cg.out");
    let mut cmd = Command::new("valgrind");
    cmd.arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", out.display()));
    if toggle {
        cmd.arg("--toggle-collect=dtpo_bench_call");
    }
    let status = cmd.arg(exe).arg("run").arg(inputs).output().ok()?;
    if !status.status.success() {
        return None;
    }
    let text = std::fs::read_to_string(&out).ok()?;
    let line = text.lines().find(|l| l.starts_with("summary:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

struct Figures {
    code: usize,
    data: usize,
    ns: f64,
    instructions: Option<f64>,
    program_delta: Option<f64>,
    wrong: usize,
    probes: usize,
}

/// Uniform random observations over `bounds`.
fn uniform_inputs(rng: &mut SplitMix64, n: usize, bounds: &[(f32, f32)]) -> Vec<Vec<f32>> {
    (0..n)
        .map(|_| bounds.iter().map(|(lo, hi)| rng.uniform(*lo, *hi)).collect())
        .collect()
}

fn next_up(x: f32) -> f32 {
    if x == 0.0 {
        f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() + 1)
    } else {
        f32::from_bits(x.to_bits() - 1)
    }
}

/// Measures one generated function (`act` in f32, or `act_fixed` in Q16) of `doc`.
fn measure(
    dir: &Path,
    doc: &TreeDocument,
    bounds: &[(f32, f32)],
    fixed: bool,
    (layout, shape): (Layout, Code),
) -> Figures {
    let (precision, fn_name, ty, module) = if fixed {
        (Precision::Fixed, "act_fixed", "i32", "policy_fixed")
    } else {
        (Precision::F32, "act", "f32", "policy")
    };
    let code = generate(doc, &options(precision, layout, shape)).unwrap();
    std::fs::write(dir.join(format!("{module}.rs")), code).unwrap();
    let (code_bytes, data_bytes) = object_size(dir, module);
    let driver = format!("{module}_driver.rs");
    std::fs::write(dir.join(&driver), driver_source(module, fn_name, ty)).unwrap();
    let exe = dir.join(format!("{module}_driver"));
    rustc(dir, &["-o", exe.to_str().unwrap(), &driver]);

    let fp = FixedPoint::default();
    let encode = |obs: &[f32]| -> Vec<[u8; 4]> {
        obs.iter()
            .map(|x| {
                if fixed {
                    fp.quantize(*x).to_le_bytes()
                } else {
                    x.to_le_bytes()
                }
            })
            .collect()
    };
    let mut rng = SplitMix64::new(7);
    let random = uniform_inputs(&mut rng, CALLGRIND_CALLS, bounds);
    let inputs = dir.join(format!("{module}.in"));
    write_inputs(&inputs, random.iter().flat_map(|o| encode(o)));
    let empty = dir.join("empty.in");
    write_inputs(&empty, std::iter::empty());
    let ns: f64 = run(Command::new(&exe).arg("time").arg(&inputs)).trim().parse().unwrap();
    let instructions = callgrind(dir, &exe, &inputs, true).map(|ir| ir as f64 / CALLGRIND_CALLS as f64);
    let program_delta = match (
        callgrind(dir, &exe, &inputs, false),
        callgrind(dir, &exe, &empty, false),
    ) {
        (Some(n), Some(zero)) => Some((n as f64 - zero as f64) / CALLGRIND_CALLS as f64),
        _ => None,
    };

    // Threshold probes: for every split, t, next_up(t), next_down(t) (in fixed point: the integer
    // threshold T, T + 1, T - 1), each with the other features random.
    let tree = &doc.tree;
    let mut probes: Vec<Vec<f32>> = Vec::new();
    let mut probes_q: Vec<Vec<i32>> = Vec::new();
    for node in tree.nodes() {
        if let Node::Split { feature, threshold, .. } = *node {
            let t = threshold;
            let tq = fp.threshold(t).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
            for k in 0..3 {
                for _ in 0..PROBES_PER_THRESHOLD {
                    let mut obs: Vec<f32> = bounds.iter().map(|(lo, hi)| rng.uniform(*lo, *hi)).collect();
                    obs[feature as usize] = [t, next_up(t), -next_up(-t)][k];
                    let mut q: Vec<i32> = obs.iter().map(|x| fp.quantize(*x)).collect();
                    q[feature as usize] = [tq, tq.saturating_add(1), tq.saturating_sub(1)][k];
                    probes.push(obs);
                    probes_q.push(q);
                }
            }
        }
    }
    let probe_file = dir.join(format!("{module}.probes"));
    let out_file = dir.join(format!("{module}.out"));
    if fixed {
        write_inputs(&probe_file, probes_q.iter().flatten().map(|q| q.to_le_bytes()));
    } else {
        write_inputs(&probe_file, probes.iter().flatten().map(|x| x.to_le_bytes()));
    }
    run(Command::new(&exe).arg("eval").arg(&probe_file).arg(&out_file));
    let outputs = std::fs::read(&out_file).unwrap();
    let act_dim = doc.action.command_dim();
    let mut wrong = 0;
    for (i, got) in outputs.chunks_exact(4 * act_dim).enumerate() {
        let want: Vec<[u8; 4]> = if fixed {
            let leaf = tree.leaf_id_fixed(&probes_q[i], fp).unwrap();
            let Some(Leaf::Continuous { mean, .. }) = tree.leaf_by_id(leaf) else {
                unreachable!()
            };
            mean.iter().map(|m| fp.quantize(*m).to_le_bytes()).collect()
        } else {
            tree.mean(&probes[i]).unwrap().iter().map(|m| m.to_le_bytes()).collect()
        };
        if want.concat() != got {
            wrong += 1;
        }
    }
    Figures {
        code: code_bytes,
        data: data_bytes,
        ns,
        instructions,
        program_delta,
        wrong,
        probes: probes.len(),
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    let fixture = fixture();
    let r256 = random(256);
    let r4096 = random(4096);
    println!("dtpo-codegen benchmark (x86-64, rustc -C opt-level=3 -C panic=abort)\n");
    println!("| tree | codegen (`generate`, both precisions) |");
    println!("|---|---:|");
    for (name, doc, layout) in [
        ("fixture, 32 leaves", &fixture, Layout::MinSize),
        (
            "fixture, 32 leaves, `--layout min-expected`",
            &fixture,
            Layout::MinExpected,
        ),
        ("fixture, 32 leaves, `--layout trained`", &fixture, Layout::Trained),
        ("random, 256 leaves", &r256, Layout::MinSize),
        ("random, 4096 leaves", &r4096, Layout::MinSize),
    ] {
        println!("| {name} | {:.0} µs |", codegen_micros(doc, layout));
    }
    println!();
    println!(
        "| tree | function | code + constants | ns/call | instructions/call (in the function) | \
         program Δ/call | wrong decisions at thresholds |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|");
    let pendulum_box = [(-1.0, 1.0), (-1.0, 1.0), (-8.0, 8.0)];
    let random_box = [(-8.0, 8.0); 3];
    let default = (Layout::MinSize, Code::Size);
    for (name, doc, bounds, shape) in [
        ("fixture", &fixture, &pendulum_box[..], default),
        (
            "fixture, `--code speed`",
            &fixture,
            &pendulum_box[..],
            (Layout::MinSize, Code::Speed),
        ),
        (
            "fixture, `--code speed --layout min-expected`",
            &fixture,
            &pendulum_box[..],
            (Layout::MinExpected, Code::Speed),
        ),
        ("random 256", &r256, &random_box[..], default),
    ] {
        for fixed in [false, true] {
            let f = measure(&dir, doc, bounds, fixed, shape);
            let show = |x: Option<f64>| x.map_or("n/a (no valgrind)".to_owned(), |v| format!("{v:.1}"));
            println!(
                "| {name} | {} | {} B ({} + {}) | {:.2} | {} | {} | {} of {} |",
                if fixed { "`act_fixed` (Q15.16)" } else { "`act` (f32)" },
                f.code + f.data,
                f.code,
                f.data,
                f.ns,
                show(f.instructions),
                show(f.program_delta),
                f.wrong,
                f.probes
            );
        }
    }
}
