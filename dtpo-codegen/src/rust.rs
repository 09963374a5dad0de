//! The Rust emitter: items only (no inner attributes, no `use`), so that the output can be
//! `include!`d into any module of a `#![no_std]`, `#![forbid(unsafe_code)]` crate. No loops, no
//! recursion, no allocation, no arithmetic that can overflow; the only indexing is `obs[i]` and
//! `TABLE[i]` with constant `i` on fixed-size arrays, and the leaf tables of the integer functions
//! indexed by the leaf number their chain yields (one of the constants `0..N` of an `N`-row
//! table, which the compiler sees: no bounds check remains), so nothing can panic.
//!
//! The code is shaped for size on microcontrollers (Thumb-2 at `opt-level = "s"` builds every
//! 32-bit constant from two 4-byte instructions, Thumb-1 loads it from a literal pool):
//! - an `f32` function compares the bits of each feature as an integer ([`f32_cond`]), which
//!   needs no floating-point compare at all (a library call per comparison on a core without an
//!   FPU, `vcmp` + `vmrs` with one);
//! - an integer function of a continuous tree picks a leaf number and reads the leaf value from
//!   two small tables, its high half (`i8` when every value fits) and its low 16 bits, so a value
//!   costs 3 bytes instead of a `movw` + `movt` pair.

use crate::chain::{Spelling, write_chain};
use crate::ir::{Ir, IrNode, Test};
use crate::lit::{comment_text, decimal, may_look_like_a_constant, rust_f32, rust_i32, rust_str};
use crate::options::Code;
use crate::plan::{Body, Plan};
use dtpo_core::format::{ObsEncoding, TreeActions};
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
                continuous_fn(plan, ir, &names.act, &mut out);
            }
            if let Some(ir) = fixed {
                continuous_fixed_fn(plan, ir, &names.fixed, &mut out);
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
        TreeActions::Continuous { low, high } => {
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
        TreeActions::Discrete { values } => {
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

/// A split's condition: [`f32_cond`] for an `f32` test in the size shape, `obs[f] <= t` as is
/// otherwise.
fn cond(code: Code) -> impl Fn(usize, Test) -> String {
    move |feature, test| match test {
        Test::F32Le(t) if code == Code::Size => f32_cond(feature, t),
        Test::F32Le(t) => format!("obs[{feature}] <= {}", rust_f32(t)),
        Test::I32Le(t) => format!("obs[{feature}] <= {}", rust_i32(t)),
        Test::I32EqMin => format!("obs[{feature}] == i32::MIN"),
    }
}

/// `obs[f] <= t` in `f32` as a comparison of `b{f}`, the bits of `obs[f]` with a negative NaN
/// replaced by `0x7fff_ffff` ([`f32_keys`]). As a signed integer, the bits order every
/// non-negative `f32` (and put every negative one below `0`); as an unsigned one, they order
/// the negative ones (above every non-negative one). So for `t >= 0`, `x <= t` is
/// `(b as i32) <= bits(t)`: a negative `x` is below, a positive NaN above. For `t < 0` it is
/// `b >= bits(t)` unsigned: the magnitude at least `|t|`; no replaced NaN, non-negative number
/// or `-0.0` gets there, and `-∞` is the top at `0xff80_0000`. `t = -0.0` decides as `t = 0.0`.
/// Every case is checked input by input against `x <= t` in this module's tests.
pub(crate) fn f32_cond(feature: usize, t: f32) -> String {
    let bits = t.to_bits();
    if t == 0.0 {
        format!("(b{feature} as i32) <= 0")
    } else if bits >> 31 == 0 {
        format!("(b{feature} as i32) <= {}", hex(bits))
    } else {
        format!("b{feature} >= {}", hex(bits))
    }
}

/// `0x3dac_9c00`.
fn hex(bits: u32) -> String {
    format!("0x{:04x}_{:04x}", bits >> 16, bits & 0xffff)
}

/// The lines that make `b{f}` for every compared feature of an `f32` function.
fn f32_keys(features: &[usize]) -> String {
    let mut out = String::new();
    if !features.is_empty() {
        out.push_str(
            "    // Each split compares the bits of obs[f] as an integer, deciding exactly as obs[f] <= t in f32\n\
             \x20   // (NaN right, -0.0 as 0.0); a negative NaN becomes the positive 0x7fff_ffff first.\n",
        );
    }
    for f in features {
        let _ = writeln!(
            out,
            "    let b{f} = obs[{f}].to_bits();
    let b{f} = if b{f} > 0xff80_0000 {{ 0x7fff_ffff }} else {{ b{f} }};"
        );
    }
    out
}

/// The comment after each `if`: the feature name, and the `f32` threshold where the code's
/// constant is not that threshold (its bits, or its integer threshold).
fn cond_comment<'a>(plan: &'a Plan<'a>, number: Number) -> impl Fn(usize, f32) -> String + 'a {
    let literal = number == Number::F32 && plan.options.code == Code::Speed;
    move |feature, t| {
        let name = plan
            .doc
            .features
            .get(feature)
            .map_or(String::new(), |n| comment_text(n));
        if literal {
            name
        } else {
            format!("{name} <= {}", decimal(t))
        }
    }
}

/// The attributes a function's body needs for clippy to stay quiet (`f32` thresholds are
/// literals only in the speed shape).
fn allows<L>(ir: &Ir<L>, code: Code, leaf_floats: &[f32]) -> String {
    let mut text = String::new();
    let floats = ir.tests().into_iter().filter_map(|t| match t {
        Test::F32Le(v) if code == Code::Speed => Some(v),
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

/// Opens a function body and writes its chain (after the bits of the features, for an `f32`
/// function); an empty chain (one leaf) only ignores `obs`.
fn body<L>(ir: &Ir<L>, keys: bool, spell: &Spelling<'_, L>, bind: Option<&str>, out: &mut String) {
    if ir.stats.comparisons == 0 {
        out.push_str("    let _ = obs;\n");
    } else if keys {
        out.push_str(&f32_keys(&ir.features()));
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

/// The distinct leaf values of `ir` in the order the chain prints them (left before right).
fn leaf_values_in_order(ir: &Ir<Vec<i32>>) -> Vec<Vec<i32>> {
    let mut values: Vec<Vec<i32>> = Vec::new();
    let mut stack = vec![ir.root];
    while let Some(i) = stack.pop() {
        match &ir.nodes[i] {
            IrNode::Leaf { value, .. } => {
                if !values.contains(value) {
                    values.push(value.clone());
                }
            }
            IrNode::Split { left, right, .. } => {
                stack.push(*right);
                stack.push(*left);
            }
        }
    }
    values
}

/// The leaf tables of an integer function: `HIGH` (each value's high half, `i8` when every one
/// fits) and `LOW` (its low 16 bits), one row per distinct leaf value.
fn leaf_tables(values: &[Vec<i32>]) -> String {
    let (high_ty, bytes) = if values.iter().flatten().all(|v| i8::try_from(v >> 16).is_ok()) {
        ("i8", 3)
    } else {
        ("i16", 4)
    };
    let rows = |part: &dyn Fn(i32) -> String| -> String {
        let rows: Vec<String> = values
            .iter()
            .map(|row| format!("[{}]", row.iter().map(|v| part(*v)).collect::<Vec<_>>().join(", ")))
            .collect();
        rows.join(", ")
    };
    let n = values.len();
    format!(
        "    // The chain picks a leaf; its value is (HIGH[leaf][d] << 16) | LOW[leaf][d], {bytes} bytes a value.\n\
         \x20   static HIGH: [[{high_ty}; ACT_DIM]; {n}] = [{}];\n\
         \x20   static LOW: [[u16; ACT_DIM]; {n}] = [{}];\n",
        rows(&|v| (v >> 16).to_string()),
        rows(&|v| (v & 0xffff).to_string()),
    )
}

/// `act` of a continuous tree: the leaf mean, optionally saturated.
fn continuous_fn(plan: &Plan<'_>, ir: &Ir<Vec<u32>>, name: &str, out: &mut String) {
    let places = ir.leaf_places();
    let leaf = |value: &Vec<u32>, sources: &[usize]| {
        let floats: Vec<f32> = value.iter().map(|b| f32::from_bits(*b)).collect();
        vec![format!(
            "{} // {}",
            f32_array(&floats),
            plan.leaf_comment(sources, &places)
        )]
    };
    let comment = cond_comment(plan, Number::F32);
    let cond = cond(plan.options.code);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
    out.push_str("/// The policy: the mean of the leaf that `obs` falls into (`obs[f] <= t` goes left, NaN right).\n");
    let leaf_floats: Vec<f32> = plan.leaf_means().into_iter().flatten().collect();
    out.push_str(&allows(ir, plan.options.code, &leaf_floats));
    open_continuous(plan, name, Number::F32, out);
    let keys = plan.options.code == Code::Size;
    if plan.options.clamp {
        body(ir, keys, &spell, Some("mean"), out);
        clamp_line(plan, Number::F32, out);
    } else {
        body(ir, keys, &spell, None, out);
    }
    out.push_str("}\n\n");
}

/// `act_fixed` of a continuous tree: the leaf mean, quantized, optionally saturated. With
/// comparisons, the chain yields a leaf number and the value comes from [`leaf_tables`].
fn continuous_fixed_fn(plan: &Plan<'_>, ir: &Ir<Vec<i32>>, name: &str, out: &mut String) {
    let places = ir.leaf_places();
    let values = leaf_values_in_order(ir);
    let table = ir.stats.comparisons > 0 && plan.options.code == Code::Size;
    let leaf = |value: &Vec<i32>, sources: &[usize]| {
        let text = if table {
            values.iter().position(|v| v == value).unwrap_or(0).to_string()
        } else {
            i32_array(value)
        };
        vec![format!("{text} // {}", plan.leaf_comment(sources, &places))]
    };
    let comment = cond_comment(plan, Number::I32);
    let cond = cond(plan.options.code);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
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
    out.push_str(&allows(ir, plan.options.code, &[]));
    open_continuous(plan, name, Number::I32, out);
    let bind = if plan.options.clamp { Some("mean") } else { None };
    if table {
        out.push_str(&leaf_tables(&values));
        body(ir, false, &spell, Some("leaf"), out);
        let items: Vec<String> = (0..plan.act_dim)
            .map(|d| format!("(i32::from(HIGH[leaf][{d}]) << 16) | i32::from(LOW[leaf][{d}])"))
            .collect();
        match bind {
            Some(var) => {
                let _ = writeln!(out, "    let {var} = [{}];", items.join(", "));
            }
            None => {
                let _ = writeln!(out, "    [{}]", items.join(", "));
            }
        }
    } else {
        body(ir, false, &spell, bind, out);
    }
    if plan.options.clamp {
        clamp_line(plan, Number::I32, out);
    }
    out.push_str("}\n\n");
}

/// The `--clamp` allowance and the signature of a continuous function.
fn open_continuous(plan: &Plan<'_>, name: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    if plan.options.clamp {
        out.push_str("#[allow(clippy::manual_clamp)] // clamp() has a panicking path, max/min have none\n");
    }
    let _ = writeln!(out, "pub fn {name}(obs: &[{ty}; OBS_DIM]) -> [{ty}; ACT_DIM] {{");
}

/// `--clamp`: the output, `mean` saturated to the action bounds.
fn clamp_line(plan: &Plan<'_>, number: Number, out: &mut String) {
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
}

/// `act_index` / `act_index_fixed` of a discrete tree.
fn index_fn(plan: &Plan<'_>, ir: &Ir<usize>, name: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    let places = ir.leaf_places();
    let leaf = |value: &usize, sources: &[usize]| vec![format!("{value} // {}", plan.leaf_comment(sources, &places))];
    let comment = cond_comment(plan, number);
    let cond = cond(plan.options.code);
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
    out.push_str(&allows(ir, plan.options.code, &[]));
    let _ = writeln!(out, "pub fn {name}(obs: &[{ty}; OBS_DIM]) -> usize {{");
    body(
        ir,
        number == Number::F32 && plan.options.code == Code::Size,
        &spell,
        None,
        out,
    );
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
        TreeActions::Discrete { values } => values.len(),
        TreeActions::Continuous { .. } => 1,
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

#[cfg(test)]
mod tests {
    use super::f32_cond;

    /// What the emitted condition `text` decides for feature bits `b` (after the NaN step).
    fn run(text: &str, x: f32) -> bool {
        let b = x.to_bits();
        let b = if b > 0xff80_0000 { 0x7fff_ffff } else { b };
        let parse = |hex: &str| u32::from_str_radix(&hex.trim_start_matches("0x").replace('_', ""), 16).unwrap();
        if let Some(rest) = text.strip_prefix("(b0 as i32) <= ") {
            (b as i32) <= parse(rest) as i32
        } else if let Some(rest) = text.strip_prefix("b0 >= ") {
            b >= parse(rest)
        } else {
            panic!("unexpected condition {text}")
        }
    }

    #[test]
    fn bit_comparisons_decide_as_f32() {
        let mut specials: Vec<f32> = vec![
            0.0,
            f32::MIN_POSITIVE,
            1e-40,
            f32::from_bits(1),
            0.5,
            1.0,
            1.5,
            8.0,
            1e30,
            f32::MAX,
            f32::INFINITY,
        ];
        specials.extend(specials.clone().iter().map(|v| -v));
        let mut thresholds = specials.clone();
        thresholds.retain(|t| t.is_finite());
        let mut inputs = specials.clone();
        for t in &specials {
            inputs.extend([t.next_up(), t.next_down()]);
        }
        // NaNs of both signs, quiet and signalling, with payloads.
        for bits in [
            0x7fc0_0000u32,
            0x7f80_0001,
            0x7fff_ffff,
            0xffc0_0000,
            0xff80_0001,
            0xffff_ffff,
        ] {
            inputs.push(f32::from_bits(bits));
        }
        let mut state = 0x1234_5678_9abc_def0u64;
        for i in 0..4000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            inputs.push(f32::from_bits(state as u32));
            if i % 10 == 0 {
                thresholds.push(f32::from_bits((state >> 32) as u32));
            }
        }
        thresholds.retain(|t| t.is_finite());
        for t in &thresholds {
            let text = f32_cond(0, *t);
            for x in &inputs {
                assert_eq!(
                    run(&text, *x),
                    *x <= *t,
                    "x = {x:?} ({:#x}), t = {t:?}: {text}",
                    x.to_bits()
                );
            }
        }
    }
}
