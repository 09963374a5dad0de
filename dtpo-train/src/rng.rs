//! Random streams. Every iteration's randomness is derived from `(seed, stream, iteration)`, so a
//! run resumed from a checkpoint draws exactly what the uninterrupted run would have drawn, and no
//! generator state needs saving.

use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator used everywhere in training.
pub type TrainRng = Xoshiro256PlusPlus;

/// What a stream is for; each gets independent numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    /// Environment resets and action noise during rollouts.
    Rollout = 1,
    /// Value-function minibatch shuffles.
    Value = 2,
    /// The regression tree's `random_state`.
    Cart = 3,
    /// In-training evaluation start states (fresh selection).
    Eval = 4,
    /// Start states of the fixed selection set.
    Selection = 5,
    /// Start states of the final evaluation (and of `dtpo-train eval --seed`).
    FinalEval = 6,
    /// Initial parameters (value network; RPO/PPO: critic, then actor).
    Init = 7,
    /// RPO/PPO: the minibatch shuffles of the policy update.
    PolicyShuffle = 8,
    /// RPO: the uniform noise added to the action mean in the update.
    RpoNoise = 9,
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The generator for `stream` at `iteration` of a run seeded with `seed`.
pub fn stream(seed: u64, stream: Stream, iteration: u64) -> TrainRng {
    let key = splitmix64(splitmix64(seed) ^ splitmix64((stream as u64) << 48 ^ iteration));
    TrainRng::seed_from_u64(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a = stream(1, Stream::Rollout, 5).next_u64();
        assert_eq!(a, stream(1, Stream::Rollout, 5).next_u64());
        assert_ne!(a, stream(1, Stream::Rollout, 6).next_u64());
        assert_ne!(a, stream(2, Stream::Rollout, 5).next_u64());
        assert_ne!(a, stream(1, Stream::Value, 5).next_u64());
    }
}
