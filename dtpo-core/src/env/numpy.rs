//! NumPy's scalar semantics that the plants reproduce: the two type-promotion rules and `np.clip`.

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
