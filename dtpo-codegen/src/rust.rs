//! The Rust emitter: items only (no inner attributes, no `use`), so that the output can be
//! `include!`d into any module of a `#![no_std]`, `#![forbid(unsafe_code)]` crate. No loops, no
//! recursion, no allocation; the only indexing is `obs[i]` and `TABLE[i]` with constant `i` on
//! fixed-size arrays, and no arithmetic at all, so nothing can panic.

use crate::chain::{Spelling, write_chain};
use crate::ir::{Ir, Test};
use crate::lit::{comment_text, decimal, may_look_like_a_constant, rust_f32, rust_i32, rust_str};
use crate::plan::{Body, Plan};
use dtpo_core::format::{ActionSpace, ObsEncoding};
use std::fmt::Write as _;

const APPROX_ALLOW: &str = "#[allow(clippy::approx_constant)] // data that merely looks like a math constant\n";
const SAME_ARMS_ALLOW: &str = "#[allow(clippy::if_same_then_else)] // equal outputs under different conditions\n";

/// The whole module.
pub(crate) fn module(plan: &Plan<'_>) -> String {
    let mut out = String::new();
    for line in crate::header::lines(plan) {
        out.push_str(
            if line.is_empty() {
                "//".to_owned()
            } else {
                format!("// {line}")
            }
            .as_str(),
        );
        out.push('\n');
    }
    out.push('\n');
    consts(plan, &mut out);
    let names = plan.names();
    match &plan.body {
        Body::Continuous { float, fixed } => {
            if let Some(ir) = float {
                let text = |bits: &Vec<u32>| f32_array(&bits.iter().map(|b| f32::from_bits(*b)).collect::<Vec<_>>());
                continuous_fn(plan, ir, &names.act, Number::F32, text, &mut out);
            }
            if let Some(ir) = fixed {
                continuous_fn(
                    plan,
                    ir,
                    &names.fixed,
                    Number::I32,
                    |q: &Vec<i32>| i32_array(q),
                    &mut out,
                );
            }
        }
        Body::Discrete { float, fixed } => {
            if let Some(ir) = float {
                index_fn(plan, ir, &names.index, Number::F32, &mut out);
                command_fn(plan, &names.act, &names.index, Number::F32, &mut out);
            }
            if let Some(ir) = fixed {
                index_fn(plan, ir, &names.index_fixed, Number::I32, &mut out);
                command_fn(plan, &names.fixed, &names.index_fixed, Number::I32, &mut out);
            }
        }
    }
    // One trailing newline, no blank line at the end.
    while out.ends_with("\n\n") {
        out.pop();
    }
    out
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Number {
    F32,
    I32,
}

impl Number {
    fn ty(self) -> &'static str {
        match self {
            Number::F32 => "f32",
            Number::I32 => "i32",
        }
    }
}

fn f32_array(values: &[f32]) -> String {
    let items: Vec<String> = values.iter().map(|v| rust_f32(*v)).collect();
    format!("[{}]", items.join(", "))
}

fn i32_array(values: &[i32]) -> String {
    let items: Vec<String> = values.iter().map(|v| rust_i32(*v)).collect();
    format!("[{}]", items.join(", "))
}

fn approx_allow(values: &[f32]) -> &'static str {
    if values.iter().any(|v| may_look_like_a_constant(*v)) {
        APPROX_ALLOW
    } else {
        ""
    }
}

fn consts(plan: &Plan<'_>, out: &mut String) {
    let doc = plan.doc;
    let names: Vec<String> = doc.features.iter().map(|f| rust_str(f)).collect();
    let _ = write!(
        out,
        "/// Observation dimensions: the length of `obs`.\n\
         pub const OBS_DIM: usize = {};\n\
         /// Action dimensions: the length of the output.\n\
         pub const ACT_DIM: usize = {};\n\
         /// Observation names, in `obs` order.\n\
         pub const FEATURES: [&str; OBS_DIM] = [{}];\n",
        plan.obs_dim,
        plan.act_dim,
        names.join(", ")
    );
    // A firmware must feed the tree what it was trained on; `FRAC_BITS` alone does not say
    // that, since an f32 tree compiled with `--precision both` has it too.
    let _ = writeln!(
        out,
        "/// The observations the tree was trained on, so what a caller must feed it: `None` for raw\n\
         /// `f32` observations; `Some(b)` for observations quantized with `b` fraction bits\n\
         /// (`dtpo_core::fixed::FixedPoint::quantize`), given to `act` dequantized.\n\
         pub const TRAINED_OBS_FRAC_BITS: Option<u32> = {};",
        match doc.obs_encoding {
            ObsEncoding::F32 => "None".to_owned(),
            ObsEncoding::Fixed(fp) => format!("Some({})", fp.frac_bits()),
        }
    );
    let fixed = plan.fixed.map(|(fp, _)| fp);
    if let Some(fp) = fixed {
        let _ = writeln!(
            out,
            "/// Fraction bits of the fixed-point observations and outputs: `q` stands for `q / 2^{0}`.\n\
             pub const FRAC_BITS: u32 = {0};",
            fp.frac_bits()
        );
    }
    match &doc.action {
        ActionSpace::Continuous { low, high } => {
            let _ = write!(
                out,
                "/// Lower action bounds.\n{}pub const ACTION_LOW: [f32; ACT_DIM] = {};\n\
                 /// Upper action bounds.\n{}pub const ACTION_HIGH: [f32; ACT_DIM] = {};\n",
                approx_allow(low),
                f32_array(low),
                approx_allow(high),
                f32_array(high)
            );
            if let Some(fp) = fixed {
                let q = |v: &[f32]| v.iter().map(|x| fp.quantize(*x)).collect::<Vec<_>>();
                let _ = write!(
                    out,
                    "/// `ACTION_LOW` quantized.\npub const ACTION_LOW_FIXED: [i32; ACT_DIM] = {};\n\
                     /// `ACTION_HIGH` quantized.\npub const ACTION_HIGH_FIXED: [i32; ACT_DIM] = {};\n",
                    i32_array(&q(low)),
                    i32_array(&q(high))
                );
            }
        }
        ActionSpace::Discrete { values } => {
            let all: Vec<f32> = values.iter().flatten().copied().collect();
            let rows: Vec<String> = values.iter().map(|r| f32_array(r)).collect();
            let _ = write!(
                out,
                "/// Number of discrete actions.\npub const N_ACTIONS: usize = {};\n\
                 /// The command sent for each action index.\n{}pub const COMMANDS: [[f32; ACT_DIM]; N_ACTIONS] = [{}];\n",
                values.len(),
                approx_allow(&all),
                rows.join(", ")
            );
            if let Some(fp) = fixed {
                let rows: Vec<String> = values
                    .iter()
                    .map(|r| i32_array(&r.iter().map(|x| fp.quantize(*x)).collect::<Vec<_>>()))
                    .collect();
                let _ = writeln!(
                    out,
                    "/// `COMMANDS` quantized (rounded to the nearest step).\n\
                     pub const COMMANDS_FIXED: [[i32; ACT_DIM]; N_ACTIONS] = [{}];",
                    rows.join(", ")
                );
            }
        }
    }
    out.push('\n');
}

fn cond(feature: usize, test: Test) -> String {
    match test {
        Test::F32Le(t) => format!("obs[{feature}] <= {}", rust_f32(t)),
        Test::I32Le(t) => format!("obs[{feature}] <= {}", rust_i32(t)),
        Test::I32EqMin => format!("obs[{feature}] == i32::MIN"),
    }
}

/// The feature name after each `if`; integer code also gets the `f32` threshold, since its
/// integer is not readable.
fn cond_comment<'a>(plan: &'a Plan<'a>, number: Number) -> impl Fn(usize, f32) -> String + 'a {
    move |feature, t| {
        let name = plan
            .doc
            .features
            .get(feature)
            .map_or(String::new(), |n| comment_text(n));
        match number {
            Number::F32 => name,
            Number::I32 => format!("{name} <= {}", decimal(t)),
        }
    }
}

/// The attributes a function's body needs for clippy to stay quiet.
fn allows<L>(ir: &Ir<L>, leaf_floats: &[f32]) -> String {
    let mut text = String::new();
    let floats = ir.tests().into_iter().filter_map(|t| match t {
        Test::F32Le(v) => Some(v),
        _ => None,
    });
    if floats.chain(leaf_floats.iter().copied()).any(may_look_like_a_constant) {
        text.push_str(APPROX_ALLOW);
    }
    if ir.has_chain_with_equal_arms() {
        text.push_str(SAME_ARMS_ALLOW);
    }
    text
}

/// Opens a function body and writes its chain; an empty chain (one leaf) only ignores `obs`.
fn body<L>(ir: &Ir<L>, spell: &Spelling<'_, L>, bind: Option<&str>, out: &mut String) {
    if ir.stats.comparisons == 0 {
        out.push_str("    let _ = obs;\n");
    }
    let mut chain = String::new();
    write_chain(&mut chain, ir, 1, spell);
    match bind {
        None => out.push_str(&chain),
        Some(var) => {
            let chain = chain.trim();
            if ir.stats.comparisons == 0 {
                // A lone leaf line, `value // comment`: the `;` goes before the comment.
                let (value, comment) = chain.split_once(" // ").unwrap_or((chain, ""));
                let _ = writeln!(out, "    let {var} = {value}; // {comment}");
            } else {
                let _ = writeln!(out, "    let {var} = {chain};");
            }
        }
    }
}

/// `act` / `act_fixed` of a continuous tree: the leaf mean, optionally saturated.
fn continuous_fn<L>(
    plan: &Plan<'_>,
    ir: &Ir<L>,
    name: &str,
    number: Number,
    leaf_text: impl Fn(&L) -> String,
    out: &mut String,
) {
    let ty = number.ty();
    let places = ir.leaf_places();
    let leaf = |value: &L, sources: &[usize]| {
        vec![format!(
            "{} // {}",
            leaf_text(value),
            plan.leaf_comment(sources, &places)
        )]
    };
    let comment = cond_comment(plan, number);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
    match number {
        Number::F32 => out.push_str(
            "/// The policy: the mean of the leaf that `obs` falls into (`obs[f] <= t` goes left, NaN right).\n",
        ),
        Number::I32 => {
            let mean = if plan.fixed.is_some_and(|(_, own)| own) {
                "the leaf mean quantized (exactly: it lies on the grid)"
            } else {
                "the leaf mean rounded to the nearest step"
            };
            let _ = writeln!(
                out,
                "/// The policy in integers only: `obs` quantized with `FRAC_BITS` fraction bits\n\
                 /// (`dtpo_core::fixed::FixedPoint::quantize`); returns {mean}."
            );
        }
    }
    let leaf_floats: Vec<f32> = match number {
        Number::F32 => plan.leaf_means().into_iter().flatten().collect(),
        Number::I32 => Vec::new(),
    };
    out.push_str(&allows(ir, &leaf_floats));
    if plan.options.clamp {
        out.push_str("#[allow(clippy::manual_clamp)] // clamp() has a panicking path, max/min have none\n");
    }
    let _ = writeln!(out, "pub fn {name}(obs: &[{ty}; OBS_DIM]) -> [{ty}; ACT_DIM] {{");
    if plan.options.clamp {
        body(ir, &spell, Some("mean"), out);
        let (low, high) = match number {
            Number::F32 => ("ACTION_LOW", "ACTION_HIGH"),
            Number::I32 => ("ACTION_LOW_FIXED", "ACTION_HIGH_FIXED"),
        };
        let items: Vec<String> = (0..plan.act_dim)
            .map(|d| format!("mean[{d}].max({low}[{d}]).min({high}[{d}])"))
            .collect();
        let _ = writeln!(
            out,
            "    // --clamp: saturate to the bounds.\n    [{}]",
            items.join(", ")
        );
    } else {
        body(ir, &spell, None, out);
    }
    out.push_str("}\n\n");
}

/// `act_index` / `act_index_fixed` of a discrete tree.
fn index_fn(plan: &Plan<'_>, ir: &Ir<usize>, name: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    let places = ir.leaf_places();
    let leaf = |value: &usize, sources: &[usize]| vec![format!("{value} // {}", plan.leaf_comment(sources, &places))];
    let comment = cond_comment(plan, number);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
    match number {
        Number::F32 => {
            out.push_str("/// The action index: the argmax (lowest on ties) of the leaf that `obs` falls into.\n")
        }
        Number::I32 => {
            out.push_str("/// The action index in integers only, `obs` quantized with `FRAC_BITS` fraction bits.\n")
        }
    }
    out.push_str(&allows(ir, &[]));
    let _ = writeln!(out, "pub fn {name}(obs: &[{ty}; OBS_DIM]) -> usize {{");
    body(ir, &spell, None, out);
    out.push_str("}\n\n");
}

/// `act` / `act_fixed` of a discrete tree: the chosen action's command, by constant indices
/// (a `match`, so that no index can be out of bounds).
fn command_fn(plan: &Plan<'_>, name: &str, index: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    let table = match number {
        Number::F32 => "COMMANDS",
        Number::I32 => "COMMANDS_FIXED",
    };
    let _ = writeln!(
        out,
        "/// The command of the chosen action: `{table}[{index}(obs)]`.\n\
         pub fn {name}(obs: &[{ty}; OBS_DIM]) -> [{ty}; ACT_DIM] {{"
    );
    let n = match &plan.doc.action {
        ActionSpace::Discrete { values } => values.len(),
        ActionSpace::Continuous { .. } => 1,
    };
    if n == 1 {
        let _ = writeln!(out, "    let _ = {index}(obs);\n    {table}[0]");
    } else {
        let _ = writeln!(out, "    match {index}(obs) {{");
        for k in 0..n - 1 {
            let _ = writeln!(out, "        {k} => {table}[{k}],");
        }
        let _ = writeln!(out, "        _ => {table}[{}],\n    }}", n - 1);
    }
    out.push_str("}\n\n");
}
