//! Z-order (Morton) codes of grid coordinates, and the choice of grid level from the sorted
//! codes of all points.

use super::{MIN_POINTS_PER_CELL, MORTON_BITS};

/// Spreads the low 21 bits of `v` so that there are two zero bits between each.
fn spread_bits(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

pub(super) fn morton(c: [u32; 3]) -> u64 {
    spread_bits(u64::from(c[0]))
        | spread_bits(u64::from(c[1])) << 1
        | spread_bits(u64::from(c[2])) << 2
}

/// Finest level whose occupied cells average at least [`MIN_POINTS_PER_CELL`] points, from
/// the sorted codes: two neighbours in Z-order share a cell at level L exactly when their
/// codes agree in the top 3L bits.
pub(super) fn choose_level(keyed: &[(u64, u32)], n: usize) -> u32 {
    // first_split[b]: adjacent pairs whose highest differing bit is b.
    let mut first_split = [0usize; 64];
    for pair in keyed.windows(2) {
        let x = pair[0].0 ^ pair[1].0;
        if x != 0 {
            first_split[63 - x.leading_zeros() as usize] += 1;
        }
    }
    let mut level = 0;
    for l in 1..=MORTON_BITS {
        // Cells at level l: 1 + pairs differing in the top 3l bits (bits >= 63 - 3l).
        let low_bit = (3 * (MORTON_BITS - l)) as usize;
        let occupied = 1 + first_split[low_bit..].iter().sum::<usize>();
        if (n as f64) / (occupied as f64) < MIN_POINTS_PER_CELL {
            break;
        }
        level = l;
    }
    level
}
