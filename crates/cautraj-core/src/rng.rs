//! The workspace's one small deterministic random-number generator (SplitMix64) and its
//! sampling helpers. Own code rather than `rand` so that the bit stream for a seed never
//! changes with a dependency upgrade: "same seed, same predictions" is a tested promise.
//!
//! The random-number policy of the workspace: this generator for every seeded choice of
//! the pipeline's own (learners' samples and bins, cross-fitting folds, splits, permutations,
//! random test scenarios), one independent [`SplitMix64::stream`] per unit of parallel work
//! so results do not depend on the thread count; `rand_chacha`'s ChaCha8 only where
//! `rand_distr`'s distributions are drawn (the simulator's traffic, the causal stage's
//! bootstrap and placebo draws) and in the causal forest's draws (the learning crate's
//! forest with `Draws::ChaCha`, whose streams the pinned reproduction numbers depend on),
//! each stream seeded by [`sub_seed`].

/// A deterministic child seed for stream `a`, item `b` of master seed `seed` (SplitMix64's
/// finaliser on a mix of the three): what the ChaCha8 streams are seeded with.
pub fn sub_seed(seed: u64, a: u64, b: u64) -> u64 {
    let mut z = seed
        .wrapping_add(a.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(b.wrapping_mul(0xD1B5_4A32_D192_ED03))
        .wrapping_add(0x2545_F491_4F6C_DD1D);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64 (Steele, Lea, Flood 2014): 64-bit state, passes BigCrush, trivially seedable.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Independent stream `stream` of master seed `seed` (used per tree / per group so that
    /// results do not depend on the order in which threads pick up work).
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mut m = Self::new(seed ^ 0x9E37_79B9_7F4A_7C15);
        let a = m.next_u64();
        let mut s = Self::new(stream.wrapping_mul(0xD1B5_4A32_D192_ED03) ^ a);
        s.next_u64();
        s
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in `0..n` (`n > 0`), Lemire's multiply-shift with rejection.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        let n = n as u64;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            let lo = m as u64;
            if lo >= n.wrapping_neg() % n {
                return (m >> 64) as usize;
            }
        }
    }

    /// Standard normal by Box–Muller (used by tests, benches and examples).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            let j = self.below(i + 1);
            v.swap(i, j);
        }
    }

    /// `k` distinct items of `from`, in random order (partial Fisher–Yates on a copy).
    pub fn choose<T: Copy>(&mut self, from: &[T], k: usize) -> Vec<T> {
        let mut v = from.to_vec();
        let k = k.min(v.len());
        for i in 0..k {
            let j = i + self.below(v.len() - i);
            v.swap(i, j);
        }
        v.truncate(k);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn below_is_in_range_and_roughly_uniform() {
        let mut r = SplitMix64::new(1);
        let mut counts = [0usize; 7];
        for _ in 0..70_000 {
            counts[r.below(7)] += 1;
        }
        for c in counts {
            assert!((9_000..11_000).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn streams_differ_and_repeat() {
        let a: Vec<u64> = (0..4)
            .map(|_| SplitMix64::stream(5, 1).next_u64())
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(
            SplitMix64::stream(5, 1).next_u64(),
            SplitMix64::stream(5, 2).next_u64()
        );
    }

    #[test]
    fn choose_gives_distinct_items() {
        let mut r = SplitMix64::new(3);
        let from: Vec<u32> = (0..50).collect();
        let mut c = r.choose(&from, 20);
        c.sort_unstable();
        c.dedup();
        assert_eq!(c.len(), 20);
    }
}
