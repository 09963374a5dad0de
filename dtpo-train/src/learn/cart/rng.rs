//! scikit-learn's tree-building random numbers.
//!
//! sklearn seeds a numpy `RandomState` (MT19937) with the integer `random_state`, draws one
//! `randint(0, RAND_R_MAX)` from it as the seed of a 32-bit xorshift generator
//! (`our_rand_r` in `sklearn/utils/_random.pxd`), and uses that generator for the feature
//! visiting order of `BestSplitter`.

/// `RAND_R_MAX` of `sklearn/tree/_utils.pxd`.
pub(super) const RAND_R_MAX: u32 = 0x7FFF_FFFF;

/// The seed sklearn 1.2 gives its splitter for an integer `random_state`:
/// `numpy.random.RandomState(random_state).randint(0, RAND_R_MAX)`.
///
/// numpy's legacy `randint` for a range that fits 32 bits draws 32-bit MT19937 outputs,
/// masks them with the smallest all-ones mask covering the range (`0x7FFF_FFFF`) and rejects
/// values above `high - 1`.
pub fn sklearn_rand_r_state(random_state: u32) -> u32 {
    let mut mt = Mt19937::new(random_state);
    loop {
        let v = mt.next_u32() & RAND_R_MAX;
        if v < RAND_R_MAX {
            return v;
        }
    }
}

/// `our_rand_r`: 32-bit xorshift (13, 17, 5), result reduced to `[0, RAND_R_MAX]`.
#[inline]
pub(super) fn our_rand_r(seed: &mut u32) -> u32 {
    if *seed == 0 {
        *seed = 1;
    }
    let mut s = *seed;
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    *seed = s;
    s % (RAND_R_MAX + 1)
}

/// `rand_int(low, high)`: an integer in `[low, high)`, as sklearn computes it.
#[inline]
pub(super) fn rand_int(low: usize, high: usize, seed: &mut u32) -> usize {
    low + (our_rand_r(seed) as usize) % (high - low)
}

/// Minimal MT19937 with numpy's legacy integer seeding (`init_genrand`).
struct Mt19937 {
    state: [u32; 624],
    pos: usize,
}

impl Mt19937 {
    fn new(seed: u32) -> Self {
        let mut state = [0u32; 624];
        state[0] = seed;
        for i in 1..624 {
            let prev = state[i - 1];
            state[i] = 1_812_433_253u32
                .wrapping_mul(prev ^ (prev >> 30))
                .wrapping_add(i as u32);
        }
        Mt19937 { state, pos: 624 }
    }

    fn regenerate(&mut self) {
        const UPPER: u32 = 0x8000_0000;
        const LOWER: u32 = 0x7FFF_FFFF;
        for i in 0..624 {
            let y = (self.state[i] & UPPER) | (self.state[(i + 1) % 624] & LOWER);
            let mut v = self.state[(i + 397) % 624] ^ (y >> 1);
            if y & 1 != 0 {
                v ^= 0x9908_B0DF;
            }
            self.state[i] = v;
        }
        self.pos = 0;
    }

    fn next_u32(&mut self) -> u32 {
        if self.pos >= 624 {
            self.regenerate();
        }
        let mut y = self.state[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9D2C_5680;
        y ^= (y << 15) & 0xEFC6_0000;
        y ^= y >> 18;
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mt19937_reference_output() {
        // First outputs of the reference MT19937 for init_genrand(5489).
        let mut mt = Mt19937::new(5489);
        assert_eq!(mt.next_u32(), 3_499_211_612);
        assert_eq!(mt.next_u32(), 581_869_302);
        assert_eq!(mt.next_u32(), 3_890_346_734);
    }

    #[test]
    fn rand_r_state_matches_numpy() {
        // numpy.random.RandomState(s).randint(0, 0x7FFFFFFF) for these seeds.
        assert_eq!(sklearn_rand_r_state(0), 209_652_396);
        assert_eq!(sklearn_rand_r_state(1), 1_791_095_845);
        assert_eq!(sklearn_rand_r_state(42), 1_608_637_542);
        assert_eq!(sklearn_rand_r_state(123), 843_828_734);
        assert_eq!(sklearn_rand_r_state(u32::MAX), 419_326_371);
    }

    #[test]
    fn our_rand_r_zero_seed_becomes_one() {
        let mut a = 0u32;
        let mut b = 1u32;
        assert_eq!(our_rand_r(&mut a), our_rand_r(&mut b));
        assert_eq!(a, b);
        // xorshift of 1: 1 ^ (1 << 13) = 8193; ^ (>> 17) = 8193; ^ (<< 5) = 8193 ^ 262176.
        assert_eq!(a, 8193 ^ (8193 << 5));
    }
}
