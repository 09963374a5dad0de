//! The C emitter: a C99 header of `static inline` functions over `float` / `int32_t`, the same
//! decision structures as the Rust output. Outputs are written through an `out` array (C cannot
//! return arrays); names are prefixed with the upper-cased function name, since C has no modules.
//! Thresholds are hexadecimal float literals, exact whatever the compiler's decimal conversion.

use crate::chain::{Spelling, write_chain};
use crate::ir::{Ir, Test};
use crate::lit::{c_f32, c_i32, c_str, comment_text, decimal};
use crate::plan::{Body, Plan};
use dtpo_core::format::TreeActions;
use std::fmt::Write as _;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Number {
    Float,
    Int,
}

impl Number {
    fn ty(self) -> &'static str {
        match self {
            Number::Float => "float",
            Number::Int => "int32_t",
        }
    }
}

fn floats(values: &[f32]) -> String {
    let items: Vec<String> = values.iter().map(|v| c_f32(*v)).collect();
    format!("{{{}}}", items.join(", "))
}

fn ints(values: &[i32]) -> String {
    let items: Vec<String> = values.iter().map(|v| c_i32(*v)).collect();
    format!("{{{}}}", items.join(", "))
}

/// The whole header.
pub(crate) fn header(plan: &Plan<'_>) -> String {
    let mut out = String::new();
    for line in crate::header::lines(plan) {
        let _ = writeln!(out, "// {line}");
    }
    let names = plan.names();
    let p = names.act.to_ascii_uppercase();
    let guard = format!("DTPO_POLICY_{p}_H");
    let _ = write!(
        out,
        "\n#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n#include <stdint.h>\n\n\
         #define {p}_OBS_DIM {}\n#define {p}_ACT_DIM {}\n",
        plan.obs_dim, plan.act_dim
    );
    let features: Vec<String> = plan.doc.features.iter().map(|f| c_str(f)).collect();
    let _ = writeln!(
        out,
        "static const char *const {p}_FEATURES[{p}_OBS_DIM] = {{{}}};",
        features.join(", ")
    );
    let fixed = plan.fixed.map(|(fp, _)| fp);
    if let Some(fp) = fixed {
        let _ = writeln!(out, "#define {p}_FRAC_BITS {}", fp.frac_bits());
    }
    match &plan.doc.action {
        TreeActions::Continuous { low, high } => {
            let _ = writeln!(out, "static const float {p}_ACTION_LOW[{p}_ACT_DIM] = {};", floats(low));
            let _ = writeln!(
                out,
                "static const float {p}_ACTION_HIGH[{p}_ACT_DIM] = {};",
                floats(high)
            );
            if let Some(fp) = fixed {
                let q = |v: &[f32]| v.iter().map(|x| fp.quantize(*x)).collect::<Vec<_>>();
                let _ = writeln!(
                    out,
                    "static const int32_t {p}_ACTION_LOW_FIXED[{p}_ACT_DIM] = {};\n\
                     static const int32_t {p}_ACTION_HIGH_FIXED[{p}_ACT_DIM] = {};",
                    ints(&q(low)),
                    ints(&q(high))
                );
            }
        }
        TreeActions::Discrete { values } => {
            let rows: Vec<String> = values.iter().map(|r| floats(r)).collect();
            let _ = writeln!(
                out,
                "#define {p}_N_ACTIONS {}\nstatic const float {p}_COMMANDS[{p}_N_ACTIONS][{p}_ACT_DIM] = {{{}}};",
                values.len(),
                rows.join(", ")
            );
            if let Some(fp) = fixed {
                let rows: Vec<String> = values
                    .iter()
                    .map(|r| ints(&r.iter().map(|x| fp.quantize(*x)).collect::<Vec<_>>()))
                    .collect();
                let _ = writeln!(
                    out,
                    "static const int32_t {p}_COMMANDS_FIXED[{p}_N_ACTIONS][{p}_ACT_DIM] = {{{}}};",
                    rows.join(", ")
                );
            }
        }
    }
    out.push('\n');
    match &plan.body {
        Body::Continuous { float, fixed } => {
            if let Some(ir) = float {
                let text = |bits: &Vec<u32>| bits.iter().map(|b| c_f32(f32::from_bits(*b))).collect::<Vec<_>>();
                continuous_fn(plan, ir, &names.act, Number::Float, text, &mut out);
            }
            if let Some(ir) = fixed {
                let text = |q: &Vec<i32>| q.iter().map(|v| c_i32(*v)).collect::<Vec<_>>();
                continuous_fn(plan, ir, &names.fixed, Number::Int, text, &mut out);
            }
        }
        Body::Discrete { float, fixed } => {
            if let Some(ir) = float {
                index_fn(plan, ir, &names.index, Number::Float, &mut out);
                command_fn(plan, &names.act, &names.index, Number::Float, &mut out);
            }
            if let Some(ir) = fixed {
                index_fn(plan, ir, &names.index_fixed, Number::Int, &mut out);
                command_fn(plan, &names.fixed, &names.index_fixed, Number::Int, &mut out);
            }
        }
    }
    let _ = writeln!(out, "#endif // {guard}");
    out
}

fn cond(feature: usize, test: Test) -> String {
    match test {
        Test::F32Le(t) => format!("(obs[{feature}] <= {})", c_f32(t)),
        Test::I32Le(t) => format!("(obs[{feature}] <= {})", c_i32(t)),
        Test::I32EqMin => format!("(obs[{feature}] == INT32_MIN)"),
    }
}

fn cond_comment<'a>(plan: &'a Plan<'a>) -> impl Fn(usize, f32) -> String + 'a {
    move |feature, t| {
        let name = plan
            .doc
            .features
            .get(feature)
            .map_or(String::new(), |n| comment_text(n));
        format!("{name} <= {}", decimal(t))
    }
}

fn write_body<L>(ir: &Ir<L>, spell: &Spelling<'_, L>, out: &mut String) {
    if ir.stats.comparisons == 0 {
        out.push_str("    (void)obs;\n");
    }
    write_chain(out, ir, 1, spell);
}

fn continuous_fn<L>(
    plan: &Plan<'_>,
    ir: &Ir<L>,
    name: &str,
    number: Number,
    leaf_text: impl Fn(&L) -> Vec<String>,
    out: &mut String,
) {
    let ty = number.ty();
    let p = plan.names().act.to_ascii_uppercase();
    let places = ir.leaf_places();
    let leaf = |value: &L, sources: &[usize]| {
        let stores: Vec<String> = leaf_text(value)
            .iter()
            .enumerate()
            .map(|(d, v)| format!("out[{d}] = {v};"))
            .collect();
        vec![format!(
            "{} // {}",
            stores.join(" "),
            plan.leaf_comment(sources, &places)
        )]
    };
    let comment = cond_comment(plan);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
    let _ = writeln!(
        out,
        "// {}\nstatic inline void {name}(const {ty} obs[{p}_OBS_DIM], {ty} out[{p}_ACT_DIM]) {{",
        match number {
            Number::Float => "The policy: writes the mean of the leaf that obs falls into (NaN goes right).",
            Number::Int => "The policy in integers only, obs quantized with FRAC_BITS fraction bits.",
        }
    );
    write_body(ir, &spell, out);
    if plan.options.clamp {
        let sfx = if number == Number::Int { "_FIXED" } else { "" };
        out.push_str("    // --clamp: saturate to the bounds.\n");
        for d in 0..plan.act_dim {
            let (lo, hi) = (
                format!("{p}_ACTION_LOW{sfx}[{d}]"),
                format!("{p}_ACTION_HIGH{sfx}[{d}]"),
            );
            let _ = writeln!(
                out,
                "    out[{d}] = out[{d}] < {lo} ? {lo} : (out[{d}] > {hi} ? {hi} : out[{d}]);"
            );
        }
    }
    out.push_str("}\n\n");
}

fn index_fn(plan: &Plan<'_>, ir: &Ir<usize>, name: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    let p = plan.names().act.to_ascii_uppercase();
    let places = ir.leaf_places();
    let leaf =
        |value: &usize, sources: &[usize]| vec![format!("return {value}; // {}", plan.leaf_comment(sources, &places))];
    let comment = cond_comment(plan);
    let spell = Spelling {
        cond: &cond,
        cond_comment: &comment,
        leaf: &leaf,
    };
    let _ = writeln!(
        out,
        "// The action index (the leaf's argmax, lowest on ties).\nstatic inline size_t {name}(const {ty} obs[{p}_OBS_DIM]) {{"
    );
    write_body(ir, &spell, out);
    out.push_str("}\n\n");
}

fn command_fn(plan: &Plan<'_>, name: &str, index: &str, number: Number, out: &mut String) {
    let ty = number.ty();
    let p = plan.names().act.to_ascii_uppercase();
    let table = match number {
        Number::Float => format!("{p}_COMMANDS"),
        Number::Int => format!("{p}_COMMANDS_FIXED"),
    };
    let _ = writeln!(
        out,
        "// The command of the chosen action.\nstatic inline void {name}(const {ty} obs[{p}_OBS_DIM], {ty} out[{p}_ACT_DIM]) {{\n    const size_t k = {index}(obs);"
    );
    for d in 0..plan.act_dim {
        let _ = writeln!(out, "    out[{d}] = {table}[k][{d}];");
    }
    out.push_str("}\n\n");
}
