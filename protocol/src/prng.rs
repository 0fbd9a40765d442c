//! A small deterministic pseudo-random generator for the `Pseudo` sampling mode (thesis §3.2.3
//! compares pseudo- against quasi-random sampling). PCG32 (O'Neill's XSH-RR output on a 64-bit
//! LCG), seeded through SplitMix64 so that nearby seeds give unrelated streams. Written here so
//! that the protocol crate needs no `rand` and a shader can reproduce it with 32-bit words.

/// SplitMix64 finaliser: a bijective 64-bit mix.
#[inline]
pub fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// PCG32 generator.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pcg32 {
    state: u64,
    increment: u64,
}

const PCG_MULTIPLIER: u64 = 6_364_136_223_846_793_005;

impl Pcg32 {
    /// A generator for `seed` on stream `stream` (any values).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Self {
            state: 0,
            increment: (splitmix64(stream) << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(splitmix64(seed));
        rng.next_u32();
        rng
    }

    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(PCG_MULTIPLIER)
            .wrapping_add(self.increment);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1 − 2⁻²⁴], like [`crate::sobol::unit_f32`].
    #[inline]
    pub fn next_unit_f32(&mut self) -> f32 {
        crate::sobol::unit_f32(self.next_u32())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_seed_dependent() {
        let a: Vec<u32> = (0..8)
            .scan(Pcg32::new(7, 1), |r, _| Some(r.next_u32()))
            .collect();
        let b: Vec<u32> = (0..8)
            .scan(Pcg32::new(7, 1), |r, _| Some(r.next_u32()))
            .collect();
        let c: Vec<u32> = (0..8)
            .scan(Pcg32::new(8, 1), |r, _| Some(r.next_u32()))
            .collect();
        let d: Vec<u32> = (0..8)
            .scan(Pcg32::new(7, 2), |r, _| Some(r.next_u32()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn roughly_uniform() {
        let mut rng = Pcg32::new(42, 0);
        let mut buckets = [0u32; 16];
        let n = 160_000;
        for _ in 0..n {
            buckets[(rng.next_unit_f32() * 16.0) as usize] += 1;
        }
        // Each bucket expects 10 000 with a standard deviation of ~97.
        for b in buckets {
            assert!((9_500..10_500).contains(&b), "{buckets:?}");
        }
    }
}
