//! The Sobol low-discrepancy sequence (thesis §3.2.3) that feeds point generation.
//!
//! Direction numbers: dimension 1 is the van der Corput sequence (`V_k = 2^(32−k)`); dimensions
//! 2–8 use the primitive polynomials and initial numbers of Joe and Kuo's
//! `new-joe-kuo-6.21201` table (S. Joe, F. Y. Kuo, "Constructing Sobol sequences with better
//! two-dimensional projections", SIAM J. Sci. Comput. 30, 2008), expanded to 32 bits with the
//! usual recurrence `V_i = V_{i−s} ⊕ (V_{i−s} ≫ s) ⊕ ⊕_{k<s} a_k V_{i−k}`. The table is built at
//! compile time ([`SOBOL_DIRECTIONS`]) so a shader can embed the same 8×32 words.
//!
//! Ordering: point `n` is the Gray-code Sobol point, `x_d(n) = ⊕_{k : bit k of n ⊕ (n ≫ 1)}
//! V_{d,k}` — the order of Joe and Kuo's reference generator, so the values match the published
//! unscrambled sequence (0, ½, ¾, ¼, ⅜, …). It is O(bits) per index directly and O(1) per step
//! when walking consecutive indices, since `gray(n) ⊕ gray(n+1)` has the single bit
//! `trailing_zeros(n+1)`. Values are `x / 2^32` in [0, 1); [`unit_f32`] turns them into f32
//! without rounding up to 1.

/// Dimensions available.
pub const SOBOL_DIMS: usize = 8;
/// Bits of each direction number (and of the sequence's resolution).
pub const SOBOL_BITS: usize = 32;

/// (degree s, coefficients a, initial m_1..m_s) of dimensions 2..=8, from `new-joe-kuo-6.21201`.
const JOE_KUO: [(usize, u32, [u32; 5]); SOBOL_DIMS - 1] = [
    (1, 0, [1, 0, 0, 0, 0]),
    (2, 1, [1, 3, 0, 0, 0]),
    (3, 1, [1, 3, 1, 0, 0]),
    (3, 2, [1, 1, 1, 0, 0]),
    (4, 1, [1, 1, 3, 3, 0]),
    (4, 4, [1, 3, 5, 13, 0]),
    (5, 2, [1, 1, 5, 5, 17]),
];

const fn build_directions() -> [[u32; SOBOL_BITS]; SOBOL_DIMS] {
    let mut v = [[0u32; SOBOL_BITS]; SOBOL_DIMS];
    let mut i = 0;
    while i < SOBOL_BITS {
        v[0][i] = 1 << (31 - i);
        i += 1;
    }
    let mut d = 1;
    while d < SOBOL_DIMS {
        let (s, a, m) = JOE_KUO[d - 1];
        let mut i = 0;
        while i < SOBOL_BITS {
            if i < s {
                v[d][i] = m[i] << (31 - i);
            } else {
                let mut x = v[d][i - s] ^ (v[d][i - s] >> s);
                let mut k = 1;
                while k < s {
                    x ^= ((a >> (s - 1 - k)) & 1) * v[d][i - k];
                    k += 1;
                }
                v[d][i] = x;
            }
            i += 1;
        }
        d += 1;
    }
    v
}

/// `SOBOL_DIRECTIONS[d][k]`: direction number of bit k (0 = least significant index bit) in
/// dimension d + 1, as a 32-bit binary fraction.
pub const SOBOL_DIRECTIONS: [[u32; SOBOL_BITS]; SOBOL_DIMS] = build_directions();

/// The 32-bit fraction of Sobol point `index` in dimension `dim` (0-based), or `None` past
/// [`SOBOL_DIMS`].
pub fn sobol_u32(dim: usize, index: u32) -> Option<u32> {
    let v = SOBOL_DIRECTIONS.get(dim)?;
    let mut gray = index ^ (index >> 1);
    let mut x = 0;
    while gray != 0 {
        x ^= v[gray.trailing_zeros() as usize];
        gray &= gray - 1;
    }
    Some(x)
}

/// A 32-bit fraction as f32 in [0, 1 − 2⁻²⁴]: the top 24 bits, exactly representable.
#[inline]
pub fn unit_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Sobol point `index` in the first `D` dimensions (D ≤ [`SOBOL_DIMS`], checked at compile
/// time).
pub fn sobol_point<const D: usize>(index: u32) -> [f32; D] {
    const { assert!(D <= SOBOL_DIMS) };
    std::array::from_fn(|d| sobol_u32(d, index).map_or(0.0, unit_f32))
}

/// Walks consecutive Sobol points in the first `D` dimensions at O(D) per step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SobolSequence<const D: usize> {
    /// Index of the point [`Self::next_point`] returns next.
    index: u32,
    state: [u32; D],
}

impl<const D: usize> SobolSequence<D> {
    pub fn starting_at(index: u32) -> Self {
        const { assert!(D <= SOBOL_DIMS) };
        Self {
            index,
            state: std::array::from_fn(|d| sobol_u32(d, index).unwrap_or(0)),
        }
    }

    pub fn index(&self) -> u32 {
        self.index
    }

    /// The current point as 32-bit fractions, then steps to the next index (wrapping from
    /// `u32::MAX` to 0).
    #[inline]
    pub fn next_point(&mut self) -> [u32; D] {
        let point = self.state;
        self.index = self.index.wrapping_add(1);
        match SOBOL_DIRECTIONS.get(..D) {
            Some(dirs) if self.index != 0 => {
                let bit = self.index.trailing_zeros() as usize;
                for (s, v) in self.state.iter_mut().zip(dirs) {
                    *s ^= v[bit];
                }
            }
            _ => self.state = [0; D],
        }
        point
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_points_match_the_published_sequence() {
        // Unscrambled Joe–Kuo Sobol points 0..8, dimensions 1–3 (as printed by the reference
        // generator `sobol.cc` and by SciPy's `qmc.Sobol(d=3, scramble=False)`).
        let expected: [[f32; 3]; 8] = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.75, 0.25, 0.25],
            [0.25, 0.75, 0.75],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
            [0.625, 0.125, 0.875],
            [0.125, 0.625, 0.375],
        ];
        for (n, e) in expected.iter().enumerate() {
            assert_eq!(sobol_point::<3>(n as u32), *e, "point {n}");
        }
    }

    #[test]
    fn direction_numbers_follow_the_recurrence() {
        // Dimension 3 (s = 2, a = 1, m = 1, 3): m_3 = 4·m_1 ⊕ m_1 ⊕ 2·m_2 = 4 ⊕ 1 ⊕ 6 = 3.
        assert_eq!(SOBOL_DIRECTIONS[2][2], 3 << 29);
        // Dimension 2 (s = 1): m_k = 2 m_{k−1} ⊕ m_{k−1}: 1, 3, 5, 15.
        assert_eq!(
            SOBOL_DIRECTIONS[1][..4],
            [1 << 31, 3 << 30, 5 << 29, 15 << 28]
        );
        // m_k is odd, so the lowest set bit of V_k (k counted from 1) is bit 32 − k.
        for dim in SOBOL_DIRECTIONS {
            for (k, v) in dim.iter().enumerate() {
                assert_eq!(v.trailing_zeros() as usize, 31 - k);
            }
        }
    }

    #[test]
    fn walking_equals_direct_evaluation() {
        let mut seq = SobolSequence::<8>::starting_at(1);
        for n in 1..5000u32 {
            let direct: [u32; 8] = std::array::from_fn(|d| sobol_u32(d, n).unwrap_or(u32::MAX));
            assert_eq!(seq.next_point(), direct, "index {n}");
        }
        let mut wrap = SobolSequence::<2>::starting_at(u32::MAX);
        wrap.next_point();
        assert_eq!((wrap.index(), wrap.next_point()), (0, [0, 0]));
    }

    #[test]
    fn first_power_of_two_points_stratify_every_dimension() {
        // A (t, s)-sequence in base 2: the first 2^k points hit each of 2^k intervals once.
        let k = 10;
        for dim in 0..SOBOL_DIMS {
            let mut seen = vec![false; 1 << k];
            for n in 0..(1u32 << k) {
                let x = sobol_u32(dim, n).unwrap_or(0) >> (32 - k);
                assert!(
                    !std::mem::replace(&mut seen[x as usize], true),
                    "dim {dim} index {n}"
                );
            }
        }
        assert_eq!(sobol_u32(SOBOL_DIMS, 3), None);
        assert_eq!(unit_f32(u32::MAX), 1.0 - 1.0 / 16_777_216.0);
    }
}
