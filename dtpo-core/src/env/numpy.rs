//! NumPy's scalar semantics that the plants reproduce: the two type-promotion rules and `np.clip`.

use core::cmp::Ordering;

/// How a plant's arithmetic rounds where gymnasium mixes `float32` values with Python floats.
///
/// NumPy 2 (NEP 50) keeps such an operation in `float32`: the Python float is rounded to `f32`
/// first. NumPy 1 promoted a scalar operation to `float64`. Plants whose gymnasium code never mixes
/// the two (CartPole, Acrobot, MountainCar) compute the same under both and take no `Numerics`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Numerics {
    /// `float32` where NumPy ≥ 2 keeps `float32`, as gymnasium on NumPy 2 computes it.
    #[default]
    NumPy2,
    /// All `f64`, as gymnasium on NumPy 1 computes it.
    Float64,
}

/// `np.clip(x, low, high)` for a scalar: NaN stays NaN (unlike `clamp`, which also panics on
/// inverted bounds).
pub(crate) fn clip<T: PartialOrd>(x: T, low: T, high: T) -> T {
    if x < low {
        low
    } else if x > high {
        high
    } else {
        x
    }
}

/// A number in gymnasium's Python code, typed as NumPy types it, so that arithmetic and
/// comparisons round as NumPy's do under a given [`Numerics`].
///
/// The rules, for one operation on two scalars: `float32` with `float32` stays `float32`; anything
/// with a NumPy `float64` is `float64`; a Python float (or int) with a `float32` is rounded to
/// `f32` first and stays `float32` under NumPy 2 (NEP 50: Python numbers are "weak"), and is
/// `float64` under NumPy 1 (value-based casting does not apply between scalars).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Scalar {
    /// A NumPy `float32` scalar.
    F32(f32),
    /// A NumPy `float64` scalar.
    F64(f64),
    /// A Python float or int.
    Py(f64),
}

/// Two scalars brought to the type NumPy computes their operation in.
enum Promoted {
    F32(f32, f32),
    F64(f64, f64),
    Py(f64, f64),
}

impl Scalar {
    /// The value as `f64` (exact).
    pub(crate) fn value(self) -> f64 {
        match self {
            Scalar::F32(x) => f64::from(x),
            Scalar::F64(x) | Scalar::Py(x) => x,
        }
    }

    /// The value as `f32`, as `np.array(…, dtype=np.float32)` stores it.
    pub(crate) fn to_f32(self) -> f32 {
        match self {
            Scalar::F32(x) => x,
            Scalar::F64(x) | Scalar::Py(x) => x as f32,
        }
    }

    fn promote(self, other: Scalar, numerics: Numerics) -> Promoted {
        use Scalar::{F32, Py};
        match (self, other) {
            (F32(a), F32(b)) => Promoted::F32(a, b),
            (F32(a), Py(b)) if numerics == Numerics::NumPy2 => Promoted::F32(a, b as f32),
            (Py(a), F32(b)) if numerics == Numerics::NumPy2 => Promoted::F32(a as f32, b),
            (Py(a), Py(b)) => Promoted::Py(a, b),
            (a, b) => Promoted::F64(a.value(), b.value()),
        }
    }

    fn arithmetic(
        self,
        other: Scalar,
        numerics: Numerics,
        f32_op: fn(f32, f32) -> f32,
        f64_op: fn(f64, f64) -> f64,
    ) -> Scalar {
        match self.promote(other, numerics) {
            Promoted::F32(a, b) => Scalar::F32(f32_op(a, b)),
            Promoted::F64(a, b) => Scalar::F64(f64_op(a, b)),
            Promoted::Py(a, b) => Scalar::Py(f64_op(a, b)),
        }
    }

    /// `self + other`.
    pub(crate) fn add(self, other: Scalar, numerics: Numerics) -> Scalar {
        self.arithmetic(other, numerics, |a, b| a + b, |a, b| a + b)
    }

    /// `self - other`.
    pub(crate) fn sub(self, other: Scalar, numerics: Numerics) -> Scalar {
        self.arithmetic(other, numerics, |a, b| a - b, |a, b| a - b)
    }

    /// `self * other`.
    pub(crate) fn mul(self, other: Scalar, numerics: Numerics) -> Scalar {
        self.arithmetic(other, numerics, |a, b| a * b, |a, b| a * b)
    }

    /// `self` compared with `other` in the type NumPy compares them in (`None`: a NaN).
    fn compare(self, other: Scalar, numerics: Numerics) -> Option<Ordering> {
        match self.promote(other, numerics) {
            Promoted::F32(a, b) => a.partial_cmp(&b),
            Promoted::F64(a, b) | Promoted::Py(a, b) => a.partial_cmp(&b),
        }
    }

    /// `self > other` (false with a NaN, as in Python).
    pub(crate) fn gt(self, other: Scalar, numerics: Numerics) -> bool {
        self.compare(other, numerics) == Some(Ordering::Greater)
    }

    /// `self < other`.
    pub(crate) fn lt(self, other: Scalar, numerics: Numerics) -> bool {
        self.compare(other, numerics) == Some(Ordering::Less)
    }

    /// `self >= other`.
    pub(crate) fn ge(self, other: Scalar, numerics: Numerics) -> bool {
        matches!(self.compare(other, numerics), Some(Ordering::Greater | Ordering::Equal))
    }

    /// `self == other`.
    pub(crate) fn eq(self, other: Scalar, numerics: Numerics) -> bool {
        self.compare(other, numerics) == Some(Ordering::Equal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Scalar::{F32, F64, Py};

    #[test]
    fn python_floats_meet_float32_in_f32_under_numpy2_only() {
        let third = F32(1.0 / 3.0);
        // 0.1 rounded to f32 first, then an f32 product
        assert_eq!(third.mul(Py(0.1), Numerics::NumPy2), F32((1.0f32 / 3.0) * 0.1f32));
        assert_eq!(
            third.mul(Py(0.1), Numerics::Float64),
            F64(f64::from(1.0f32 / 3.0) * 0.1)
        );
        assert_eq!(
            third.add(F64(0.1), Numerics::NumPy2),
            F64(f64::from(1.0f32 / 3.0) + 0.1)
        );
        assert_eq!(Py(0.5).sub(Py(0.25), Numerics::NumPy2), Py(0.25));
        assert_eq!(F32(0.5).add(F32(0.25), Numerics::Float64), F32(0.75));
    }

    #[test]
    fn comparisons_round_the_python_float_under_numpy2() {
        let f = F32(-1.2);
        assert!(f.eq(Py(-1.2), Numerics::NumPy2));
        assert!(!f.eq(Py(-1.2), Numerics::Float64));
        assert!(F32(0.45).ge(Py(0.45), Numerics::NumPy2));
        assert!(!F32(0.45).ge(Py(0.45), Numerics::Float64));
        let nan = F32(f32::NAN);
        assert!(!nan.gt(Py(0.0), Numerics::NumPy2) && !nan.lt(Py(0.0), Numerics::NumPy2));
        assert!(!Py(1.0).lt(nan, Numerics::Float64));
    }

    #[test]
    fn clip_keeps_nan() {
        assert!(clip(f64::NAN, -1.0, 1.0).is_nan());
        assert_eq!(clip(3.0, -1.0, 1.0), 1.0);
        assert_eq!(clip(-3.0f32, -1.0, 1.0), -1.0);
    }
}
