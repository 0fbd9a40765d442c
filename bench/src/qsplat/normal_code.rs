//! The 14-bit normals and 2-bit normal cones of QSplat 1.0 (`qsplat_normquant.{h,cpp}`).
//!
//! A normal is stored as its dominant axis and sign A (6 values) and the two other components
//! U, V, each warped by 4/π·atan and cut into 52 bins: index = A·2704 + U·52 + V. Decoding takes
//! the bin centre back through tan and rebuilds the dominant component as √(1 − u² − v²).
//! Indices 16224..16384 are unused and decode to +Z, as in the original table.
//!
//! The cone code c = ⌊4·√(sin θ)⌋ of the cone half-angle θ; the viewer bounds sin θ from above
//! by (1 + c)²/16, and c = 3 means "never back-face cull".

use std::sync::OnceLock;

/// Bins per warped component.
pub const BINS: u16 = 52;
/// Indices the table defines (6 axes × 52 × 52); the rest decode to +Z.
pub const DEFINED: u16 = 6 * BINS * BINS;
/// The cone code that disables back-face culling.
pub const CONE_NEVER_CULL: u8 = 3;

/// The unit normal of a 14-bit index (the top 14 bits of the record's second word).
pub fn decode(index: u16) -> [f32; 3] {
    static TABLE: OnceLock<Vec<[f32; 3]>> = OnceLock::new();
    let table = TABLE.get_or_init(|| (0..1u16 << 14).map(compute).collect());
    table
        .get(usize::from(index))
        .copied()
        .unwrap_or([0.0, 0.0, 1.0])
}

fn compute(index: u16) -> [f32; 3] {
    if index >= DEFINED {
        return [0.0, 0.0, 1.0];
    }
    let axis = index / (BINS * BINS);
    let u = unwarp((index / BINS) % BINS);
    let v = unwarp(index % BINS);
    // Every index the encoder can produce has u² + v² ≤ 2/3; the clamp only keeps hand-made
    // indices from decoding to NaN (the original would).
    let major = (1.0 - u * u - v * v).max(0.0).sqrt();
    let major = if axis % 2 == 1 { -major } else { major };
    let n = match axis / 2 {
        0 => [major, u, v],
        1 => [v, major, u],
        _ => [u, v, major],
    };
    normalize(n)
}

/// Bin centre of a warped component, mapped back through tan.
fn unwarp(bin: u16) -> f32 {
    let warped = (f32::from(bin) + 0.5) * 2.0 / f32::from(BINS) - 1.0;
    (warped * std::f32::consts::FRAC_PI_4)
        .tan()
        .clamp(-1.0, 1.0)
}

fn normalize(n: [f32; 3]) -> [f32; 3] {
    let len = n.iter().map(|c| c * c).sum::<f32>().sqrt();
    if len > 0.0 {
        n.map(|c| c / len)
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// The viewer's upper bound on sin θ for a cone code: (1 + c)²/16.
pub fn cone_sin_bound(code: u8) -> f32 {
    let k = f32::from(code.min(3)) + 1.0;
    k * k / 16.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    #[test]
    fn every_index_is_unit_and_finite() {
        for i in 0..1u16 << 14 {
            let n = decode(i);
            assert!(n.iter().all(|c| c.is_finite()), "index {i}");
            assert!((dot(n, n) - 1.0).abs() < 1e-5, "index {i}: {n:?}");
        }
    }

    #[test]
    fn axis_centres_decode_near_the_axes() {
        // U = V = 25 is the bin just below 0; the decoded normal is within one bin of the axis.
        let centre = 25 * BINS + 25;
        let axes = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        for (a, axis) in axes.iter().enumerate() {
            let n = decode(a as u16 * BINS * BINS + centre);
            assert!(dot(n, *axis) > 0.998, "axis {a}: {n:?}");
        }
        assert_eq!(decode(DEFINED), [0.0, 0.0, 1.0]);
        assert_eq!(decode(u16::MAX), [0.0, 0.0, 1.0]);
    }

    #[test]
    fn component_layout_follows_the_axis() {
        // Positive Y: U is z, V is x. The top U bin makes z clearly positive.
        let n = decode(2 * BINS * BINS + 51 * BINS + 25);
        assert!(n[1] > 0.0 && n[2] > 0.5 && n[0].abs() < 0.05, "{n:?}");
        // Negative Z: U is x, V is y; the top V bin makes y positive.
        let n = decode(5 * BINS * BINS + 25 * BINS + 51);
        assert!(n[2] < 0.0 && n[1] > 0.5 && n[0].abs() < 0.05, "{n:?}");
    }

    #[test]
    fn cone_bounds() {
        assert_eq!(cone_sin_bound(0), 1.0 / 16.0);
        assert_eq!(cone_sin_bound(1), 0.25);
        assert_eq!(cone_sin_bound(2), 9.0 / 16.0);
        assert_eq!(cone_sin_bound(3), 1.0);
    }
}
