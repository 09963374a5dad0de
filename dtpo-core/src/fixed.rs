//! Signed 32-bit fixed point: the quantizer and the integer tree evaluation.
//!
//! `q = quantize(x)` is `x · 2^frac_bits` rounded to nearest (ties to even) and saturated to the
//! `i32` range; `dequantize(q)` is `q · 2^-frac_bits` rounded to `f32`. A tree whose
//! `obs_encoding` is fixed was trained on `dequantize(quantize(obs))`. Its integer threshold for a
//! split at `t` is the largest `q` with `dequantize(q) <= t` ([`FixedPoint::threshold`]), so the
//! integer comparison `q <= T` decides exactly as the `f32` comparison on the dequantized value,
//! for every `i32`.
//!
//! NaN quantizes to `i32::MAX`, so that the integer tree sends it right at every split, as the
//! `f32` tree does with NaN (the one exception is a split whose threshold is at or beyond the top
//! of the range, which sends every integer left). ±∞ saturate.

use crate::tree::{InferenceError, Node, TreePolicy};

/// A fixed-point format with `frac_bits` fraction bits in an `i32`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct FixedPoint {
    frac_bits: u8,
}

impl Default for FixedPoint {
    /// Q15.16.
    fn default() -> Self {
        FixedPoint {
            frac_bits: Self::DEFAULT_FRAC_BITS,
        }
    }
}

impl FixedPoint {
    /// The default: 16 fraction bits (resolution 1.5e-5, range ±32768).
    pub const DEFAULT_FRAC_BITS: u8 = 16;
    /// The most fraction bits (range ±1).
    pub const MAX_FRAC_BITS: u8 = 31;

    /// A format with `frac_bits` fraction bits, `None` above [`Self::MAX_FRAC_BITS`].
    pub const fn new(frac_bits: u8) -> Option<Self> {
        if frac_bits <= Self::MAX_FRAC_BITS {
            Some(FixedPoint { frac_bits })
        } else {
            None
        }
    }

    /// Fraction bits.
    pub const fn frac_bits(self) -> u8 {
        self.frac_bits
    }

    fn scale(self) -> f64 {
        (1u64 << self.frac_bits) as f64
    }

    /// `x · 2^k`, rounded to nearest with ties to even, saturated; NaN → `i32::MAX`.
    pub fn quantize(self, x: f32) -> i32 {
        if x.is_nan() {
            return i32::MAX;
        }
        // Exact: an f32 times a power of two up to 2^31 is representable in f64.
        let s = f64::from(x) * self.scale();
        if s >= i32::MAX as f64 {
            i32::MAX
        } else if s <= i32::MIN as f64 {
            i32::MIN
        } else {
            libm::rint(s) as i32
        }
    }

    /// `q · 2^-k` rounded to the nearest `f32` (exact while `|q| < 2^24`).
    pub fn dequantize(self, q: i32) -> f32 {
        (f64::from(q) / self.scale()) as f32
    }

    /// The integer threshold `T` for an `f32` threshold `t`: the largest `q` with
    /// `dequantize(q) <= t`, so that `q <= T ⟺ dequantize(q) <= t` for every `i32` `q`.
    /// `i32::MIN − 1` when no `q` qualifies (every input goes right); `i32::MAX` when all do.
    pub fn threshold(self, t: f32) -> i64 {
        // Fast path: while |q| < 2^24, dequantize(q) = q·2^-k exactly, so the answer is
        // floor(t·2^k) (exact in f64) as long as it and its successor are in that range.
        if t.is_finite() {
            let c = libm::floor(f64::from(t) * self.scale());
            const EXACT: f64 = (1u64 << 24) as f64;
            if c > -EXACT && c + 1.0 < EXACT {
                return c as i64;
            }
        }
        // In general: dequantize is monotone, so binary search on the predicate.
        let (mut lo, mut hi) = (i64::from(i32::MIN) - 1, i64::from(i32::MAX) + 1);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if self.dequantize(mid as i32) <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// `x` is exactly a multiple of `2^-k` inside the `i32` range.
    pub fn is_on_grid(self, x: f32) -> bool {
        if !x.is_finite() {
            return false;
        }
        let s = f64::from(x) * self.scale();
        s == libm::rint(s) && s >= i32::MIN as f64 && s <= i32::MAX as f64
    }
}

/// The format a generated policy's `TRAINED_OBS_FRAC_BITS` names: `None` for a tree trained on
/// raw `f32` observations. In a `const`, an out-of-range value fails the build.
pub const fn trained_format(frac_bits: Option<u32>) -> Option<FixedPoint> {
    match frac_bits {
        None => None,
        Some(bits) if bits <= FixedPoint::MAX_FRAC_BITS as u32 => FixedPoint::new(bits as u8),
        Some(_) => panic!("TRAINED_OBS_FRAC_BITS out of range"),
    }
}

/// A generated policy's `f32` `act`, fed what its tree was trained on: `obs` itself for an `f32`
/// tree (`format` `None`), `dequantize(quantize(obs))` for a fixed-point one, so that it decides
/// exactly as the trainer's evaluation did.
pub fn act_as_trained<const OBS: usize, const M: usize>(
    format: Option<FixedPoint>,
    act: impl FnOnce(&[f32; OBS]) -> [f32; M],
    obs: &[f32; OBS],
) -> [f32; M] {
    match format {
        None => act(obs),
        Some(f) => act(&obs.map(|x| f.quantize(x)).map(|q| f.dequantize(q))),
    }
}

/// A generated policy's integer-only `act_fixed` (a fixed-point tree compiled with `--precision
/// fixed` or `both`, whose `FRAC_BITS` is `format`'s) on `obs` quantized, its outputs
/// dequantized: the same decisions as [`act_as_trained`], in integers.
pub fn act_fixed_as_trained<const OBS: usize, const M: usize>(
    format: FixedPoint,
    act_fixed: impl FnOnce(&[i32; OBS]) -> [i32; M],
    obs: &[f32; OBS],
) -> [f32; M] {
    act_fixed(&obs.map(|x| format.quantize(x))).map(|q| format.dequantize(q))
}

impl<N: AsRef<[Node]>, P: AsRef<[f32]>> TreePolicy<N, P> {
    /// The leaf that quantized observation `obs` falls into, deciding every split with integers
    /// only. Equal to `leaf_id` on the dequantized observation, for every input.
    pub fn leaf_id_fixed(&self, obs: &[i32], format: FixedPoint) -> Result<usize, InferenceError> {
        if obs.len() != self.obs_dim() {
            return Err(InferenceError::ObservationLength {
                expected: self.obs_dim(),
                found: obs.len(),
            });
        }
        Ok(self.walk(|feature, threshold| match obs.get(feature) {
            Some(q) => i64::from(*q) <= format.threshold(threshold),
            None => false,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::LeafKind;
    use proptest::prelude::*;

    const Q16: FixedPoint = FixedPoint { frac_bits: 16 };

    #[test]
    fn a_policy_is_fed_what_its_tree_was_trained_on() {
        assert_eq!(trained_format(None), None);
        assert_eq!(trained_format(Some(16)), Some(Q16));
        let obs = [0.1f32, -3.3, 1e-7];
        // an f32 tree gets the observation itself, a fixed-point one its quantized values
        let echo = |o: &[f32; 3]| *o;
        assert_eq!(act_as_trained(None, echo, &obs), obs);
        let quantized = obs.map(|x| Q16.dequantize(Q16.quantize(x)));
        assert_ne!(quantized, obs);
        assert_eq!(act_as_trained(Some(Q16), echo, &obs), quantized);
        // act_fixed sees the integers and its outputs come back dequantized
        let first_two = |q: &[i32; 3]| [q[0], q[1]];
        assert_eq!(act_fixed_as_trained(Q16, first_two, &obs), [quantized[0], quantized[1]]);
    }

    fn next_up(x: f32) -> f32 {
        if x.is_nan() || x == f32::INFINITY {
            x
        } else if x == 0.0 {
            f32::from_bits(1)
        } else if x > 0.0 {
            f32::from_bits(x.to_bits() + 1)
        } else {
            f32::from_bits(x.to_bits() - 1)
        }
    }
    fn next_down(x: f32) -> f32 {
        -next_up(-x)
    }

    #[test]
    fn quantize_rounds_to_nearest_even_and_saturates() {
        assert_eq!(Q16.quantize(1.0), 65536);
        assert_eq!(Q16.quantize(-1.5), -98304);
        // half an LSB: ties to even
        assert_eq!(Q16.quantize(0.5 / 65536.0), 0);
        assert_eq!(Q16.quantize(1.5 / 65536.0), 2);
        assert_eq!(Q16.quantize(-2.5 / 65536.0), -2);
        assert_eq!(Q16.quantize(1e9), i32::MAX);
        assert_eq!(Q16.quantize(-1e9), i32::MIN);
        assert_eq!(Q16.quantize(f32::INFINITY), i32::MAX);
        assert_eq!(Q16.quantize(f32::NEG_INFINITY), i32::MIN);
        assert_eq!(Q16.quantize(f32::NAN), i32::MAX);
        assert_eq!(Q16.quantize(-0.0), 0);
        assert_eq!(FixedPoint::new(0).unwrap().quantize(2.5), 2);
        assert_eq!(FixedPoint::new(31).unwrap().quantize(1.0), i32::MAX);
        assert_eq!(FixedPoint::new(32), None);
    }

    #[test]
    fn thresholds_bracket_the_dequantized_value() {
        for t in [
            0.0f32, -0.0, 0.1, -0.1, 1.0, 7.999, -8.0, 1e-9, 32767.9, 40000.0, -40000.0,
        ] {
            let tq = Q16.threshold(t);
            if tq >= i64::from(i32::MIN) {
                assert!(Q16.dequantize(tq as i32) <= t);
            }
            if tq < i64::from(i32::MAX) {
                assert!(Q16.dequantize((tq + 1) as i32) > t, "t = {t}");
            }
        }
        assert_eq!(Q16.threshold(-40000.0), i64::from(i32::MIN) - 1);
        assert_eq!(Q16.threshold(40000.0), i64::from(i32::MAX));
        assert_eq!(Q16.threshold(0.0), 0);
        assert_eq!(Q16.threshold(next_down(0.0)), -1);
    }

    /// The fast path agrees with the binary search everywhere it applies.
    fn threshold_by_search(fp: FixedPoint, t: f32) -> i64 {
        let (mut lo, mut hi) = (i64::from(i32::MIN) - 1, i64::from(i32::MAX) + 1);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if fp.dequantize(mid as i32) <= t {
                lo = mid
            } else {
                hi = mid
            }
        }
        lo
    }

    proptest! {
        #[test]
        fn threshold_fast_path_matches_the_search(bits in any::<u32>(), frac in 0u8..=31) {
            let t = f32::from_bits(bits);
            prop_assume!(t.is_finite());
            let fp = FixedPoint::new(frac).unwrap();
            prop_assert_eq!(fp.threshold(t), threshold_by_search(fp, t));
        }

        #[test]
        fn fixed_and_f32_trees_agree_on_quantized_inputs(
            bits in any::<u32>(), frac in 0u8..=31, dq in -3i64..=3
        ) {
            let t = f32::from_bits(bits);
            prop_assume!(t.is_finite());
            let fp = FixedPoint::new(frac).unwrap();
            let nodes = [Node::Split { feature: 0, threshold: t, left: 1, right: 2 },
                         Node::Leaf { leaf: 0 }, Node::Leaf { leaf: 1 }];
            let params = [0.0f32, 1.0, 0.0, 1.0];
            let tree = TreePolicy::new(1, LeafKind::Continuous { dim: 1 }, &nodes[..], &params[..]).unwrap();
            // the threshold, its neighbours, and integers around their quantizations
            for x in [t, next_up(t), next_down(t), 0.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let q0 = i64::from(fp.quantize(x));
                let q = (q0 + dq).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
                let by_float = tree.leaf_id(&[fp.dequantize(q)]).unwrap();
                let by_int = tree.leaf_id_fixed(&[q], fp).unwrap();
                prop_assert_eq!(by_float, by_int, "t={} x={} q={}", t, x, q);
            }
        }
    }
}
