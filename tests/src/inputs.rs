//! The inputs a generated policy is compared with the interpreter on: every threshold and its
//! `f32` neighbours (the values where a wrong comparison, a rounded literal or a misquantized
//! integer threshold shows), the special values (±0, NaN, ±∞, extremes, subnormals), and random
//! rows mixing them with values from a box somewhat wider than the thresholds'.

use dtpo_codegen::synth::SplitMix64;
use dtpo_core::fixed::FixedPoint;
use dtpo_core::format::TreeDocument;
use dtpo_core::tree::Node;

/// Values every `f32` feature is probed with, whatever the tree.
pub const SPECIAL_F32: [f32; 12] = [
    0.0,
    -0.0,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    1e-40,
    -1e-40,
    100.0,
    -100.0,
    1e30,
];

/// Values every quantized feature is probed with.
pub const SPECIAL_I32: [i32; 7] = [i32::MIN, i32::MIN + 1, i32::MAX, i32::MAX - 1, 0, 1, -1];

/// Rows each probe value is tried in (the other features drawn at random).
const ROWS_PER_PROBE: usize = 4;

/// Per feature: every split's threshold on it, and the next `f32` up and down.
pub fn threshold_probes(doc: &TreeDocument) -> Vec<Vec<f32>> {
    let mut probes = vec![Vec::new(); doc.features.len()];
    for node in doc.tree.nodes() {
        if let Node::Split { feature, threshold, .. } = *node {
            probes[feature as usize].extend([threshold, threshold.next_up(), threshold.next_down()]);
        }
    }
    probes
}

/// Per feature, for the integer functions: each split's integer threshold and ±1, and the
/// quantized threshold and its neighbours.
pub fn threshold_probes_fixed(doc: &TreeDocument, fp: FixedPoint) -> Vec<Vec<i32>> {
    let mut probes = vec![Vec::new(); doc.features.len()];
    for node in doc.tree.nodes() {
        if let Node::Split { feature, threshold, .. } = *node {
            let t = fp.threshold(threshold);
            let p = &mut probes[feature as usize];
            for d in -1..=1 {
                p.push((t + d).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32);
            }
            p.extend([threshold, threshold.next_up(), threshold.next_down()].map(|x| fp.quantize(x)));
        }
    }
    probes
}

/// One `f32` feature value: a probe of that feature, a special value, or uniform over ±10.
pub fn pick_f32(rng: &mut SplitMix64, probes: &[f32]) -> f32 {
    match rng.below(10) {
        0..=3 if !probes.is_empty() => probes[rng.below(probes.len())],
        4 => SPECIAL_F32[rng.below(SPECIAL_F32.len())],
        _ => rng.uniform(-10.0, 10.0),
    }
}

/// One quantized feature value: a probe, a special value, any `i32`, or a quantized value of ±10.
pub fn pick_i32(rng: &mut SplitMix64, probes: &[i32], fp: FixedPoint) -> i32 {
    match rng.below(10) {
        0..=3 if !probes.is_empty() => probes[rng.below(probes.len())],
        4 => SPECIAL_I32[rng.below(SPECIAL_I32.len())],
        5 => rng.next_u64() as i32,
        _ => fp.quantize(rng.uniform(-10.0, 10.0)),
    }
}

/// Visits the rows: for every feature, each of its probes and each special value in
/// [`ROWS_PER_PROBE`] rows whose other features `pick` draws, then `random` rows drawn whole.
/// Returns the number of rows.
pub fn for_each_row<T: Copy + Default>(
    probes: &[Vec<T>],
    specials: &[T],
    random: usize,
    seed: u64,
    mut pick: impl FnMut(&mut SplitMix64, usize) -> T,
    mut visit: impl FnMut(&[T]),
) -> usize {
    let mut rng = SplitMix64::new(seed);
    let mut row = vec![T::default(); probes.len()];
    let mut count = 0;
    let mut draw = |rng: &mut SplitMix64, row: &mut [T]| {
        for (f, x) in row.iter_mut().enumerate() {
            *x = pick(rng, f);
        }
    };
    for (f, values) in probes.iter().enumerate() {
        for &v in values.iter().chain(specials) {
            for _ in 0..ROWS_PER_PROBE {
                draw(&mut rng, &mut row);
                row[f] = v;
                visit(&row);
                count += 1;
            }
        }
    }
    for _ in 0..random {
        draw(&mut rng, &mut row);
        visit(&row);
        count += 1;
    }
    count
}
