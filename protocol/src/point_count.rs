//! How many points to generate for a node (thesis §3.2.4, Table 3.1, "# quasi" column).
//!
//! A node is drawn out to γσ_p, so its screen extents are `αⁱ = γσ_pⁱ·F/z` pixels (F the focal
//! length in pixels, z the depth of μ_p). The extents are sorted descending, rounded up and
//! clamped to 1..=4, and the table gives the points that cover that ellipse when each point is
//! drawn 1.8 px wide. Nodes larger than 4 px (only when the camera is very close, typically
//! leaves that cannot split further) get the 4 px count; the renderer enlarges their points by
//! [`point_size_scale`] instead, so the clamped count still covers the node.

use glam::Vec3;

use crate::sp::SpNode;

/// γ: nodes are drawn out to γσ (99.7 % of the Gaussian).
pub const GAMMA: f32 = 3.5;

/// Largest extent the table distinguishes, in pixels.
pub const MAX_EXTENT_PX: u32 = 4;

/// Point diameter the table was measured for, in pixels.
pub const POINT_DIAMETER_PX: f32 = 1.8;

/// Table 3.1, "# quasi": ((α¹, α², α³), points) with α¹ ≥ α² ≥ α³.
pub const QUASI_POINTS_TABLE: [([u8; 3], u32); 20] = [
    ([1, 1, 1], 1),
    ([2, 1, 1], 2),
    ([3, 1, 1], 4),
    ([4, 1, 1], 4),
    ([2, 2, 1], 3),
    ([3, 2, 1], 7),
    ([4, 2, 1], 10),
    ([3, 3, 1], 7),
    ([4, 3, 1], 12),
    ([4, 4, 1], 26),
    ([2, 2, 2], 3),
    ([3, 2, 2], 4),
    ([4, 2, 2], 4),
    ([3, 3, 2], 7),
    ([4, 3, 2], 12),
    ([4, 4, 2], 26),
    ([3, 3, 3], 14),
    ([4, 3, 3], 28),
    ([4, 4, 3], 26),
    ([4, 4, 4], 54),
];

/// Most points any node gets from the table.
pub const MAX_POINTS_PER_NODE: u32 = 54;

/// Largest factor [`point_size_scale`] grows a point by: past 8× (a node over 32 px on
/// screen, i.e. a leaf seen from far too close) the squares would only turn into blocks.
pub const MAX_POINT_SIZE_SCALE: f32 = 8.0;

/// The table as a dense cube indexed by `[α¹−1][α²−1][α³−1]` (only sorted triples are set).
const QUASI_CUBE: [[[u32; 4]; 4]; 4] = {
    let mut cube = [[[0u32; 4]; 4]; 4];
    let mut i = 0;
    while i < QUASI_POINTS_TABLE.len() {
        let ([a, b, c], n) = QUASI_POINTS_TABLE[i];
        cube[a as usize - 1][b as usize - 1][c as usize - 1] = n;
        i += 1;
    }
    cube
};

/// One extent rounded up and clamped to 1..=4; NaN and +∞ count as the maximum.
fn extent_class(alpha_px: f32) -> u32 {
    if alpha_px.is_nan() {
        return MAX_EXTENT_PX;
    }
    alpha_px.ceil().clamp(1.0, MAX_EXTENT_PX as f32) as u32
}

/// Table 3.1 "# quasi": points needed to cover a node whose screen extents (pixels, each
/// rounded up and clamped to 1..=4) are α¹ ≥ α² ≥ α³. The extents may come in any order.
pub fn points_for_extents(alpha_px: [f32; 3]) -> u32 {
    let mut a = alpha_px.map(extent_class);
    a.sort_unstable_by(|x, y| y.cmp(x));
    let [a1, a2, a3] = a.map(|x| (x - 1) as usize);
    QUASI_CUBE
        .get(a1)
        .and_then(|plane| plane.get(a2))
        .and_then(|row| row.get(a3))
        .copied()
        .unwrap_or(MAX_POINTS_PER_NODE)
}

/// Factor by which a node's points are drawn larger than the base 1.8 px so that the table's
/// count, clamped at α = 4, still covers a node whose extents exceed 4 px (§3.2.4 only
/// tabulates up to 4 px; a leaf seen close up cannot split further).
///
/// The rule is `min(max(1, α¹/4), max(1, 2α²/1.8))`, capped at [`MAX_POINT_SIZE_SCALE`]
/// (α¹ ≥ α² the two largest extents):
/// - with the count fixed at the clamped row, the sample pattern along axis i is stretched by
///   `αⁱ / min(αⁱ, 4)`, so the gaps between neighbouring points grow by that factor along that
///   axis. Points are isotropic squares, so the square must grow by the *largest* stretch,
///   α¹/4. The area-based alternative (√ of the ellipse area α¹α²π per point relative to the
///   4 px case, `√(max(1, α¹/4)·max(1, α²/4))`) is the same for round nodes but only the
///   geometric mean of the stretches for an elongated one (α = 12, 3 px: √3 instead of 3),
///   which leaves gaps along its long axis: on the bunny at 1024² (fitted and 0.6× closer) it
///   left 1.8 % of the surface as holes, this rule 0.2–0.5 % (fixed 1.8 px points: 47–51 %;
///   render_bunny's close-up test);
/// - but a square never grows wider than the node itself across its narrow axis (2α², the
///   node's full width at γσ), so a thin, long node (a stray leaf of two or three scan points,
///   α = 30, 1, 1 px) stays a dotted line of small squares instead of a row of 14 px blocks.
///
/// Exactly 1 for every node the table covers (α¹ ≤ 4), so those render as before. Any order
/// of the extents; NaN extents count as 0 and +∞ gives the cap.
pub fn point_size_scale(extents_px: [f32; 3]) -> f32 {
    let mut a = extents_px.map(|x| if x.is_nan() { 0.0 } else { x });
    a.sort_unstable_by(|x, y| y.total_cmp(x));
    let stretch = a[0] / MAX_EXTENT_PX as f32;
    let node_width = 2.0 * a[1] / POINT_DIAMETER_PX;
    stretch.min(node_width).clamp(1.0, MAX_POINT_SIZE_SCALE)
}

/// Screen extents `αⁱ = γσ_pⁱ·F/z` in pixels of a node at depth `depth` (view-space distance
/// along the view axis, same units as σ_p) for focal length `focal_px`. A node at or behind the
/// eye (z ≤ 0) or with a NaN depth gets +∞ extents, i.e. the maximum count.
pub fn screen_extents_px(sigma_p: Vec3, focal_px: f32, depth: f32) -> [f32; 3] {
    if depth.is_nan() || depth <= 0.0 {
        return [f32::INFINITY; 3];
    }
    (sigma_p * (GAMMA * focal_px / depth)).to_array()
}

/// Points for `node` at `depth` with focal length `focal_px` (pixels).
pub fn points_for_node(node: &SpNode, focal_px: f32, depth: f32) -> u32 {
    points_for_extents(screen_extents_px(node.sigma_p, focal_px, depth))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_entry_is_returned() {
        for ([a, b, c], n) in QUASI_POINTS_TABLE {
            assert_eq!(
                points_for_extents([f32::from(a), f32::from(b), f32::from(c)]),
                n
            );
            // Unsorted input and fractional extents round up to the same row.
            let frac = [f32::from(c) - 0.5, f32::from(a) - 0.01, f32::from(b) - 0.3];
            assert_eq!(points_for_extents(frac), n, "{a}{b}{c}");
        }
        let sorted: Vec<_> = QUASI_POINTS_TABLE.iter().map(|(k, _)| *k).collect();
        assert!(
            sorted
                .iter()
                .all(|[a, b, c]| a >= b && b >= c && (1..=4).contains(c))
        );
        assert_eq!(sorted.len(), 20);
    }

    #[test]
    fn clamps_and_guards() {
        assert_eq!(points_for_extents([0.0, 0.0, 0.0]), 1);
        assert_eq!(points_for_extents([-3.0, 0.2, 0.9]), 1);
        assert_eq!(points_for_extents([100.0, 9.0, 5.0]), 54);
        assert_eq!(points_for_extents([f32::NAN, 1.0, 1.0]), 4);
        assert_eq!(points_for_extents([f32::INFINITY, 4.0, 0.5]), 26);
        assert_eq!(points_for_extents([f32::NAN; 3]), 54);
    }

    #[test]
    fn point_size_scale_grows_past_the_table() {
        // Everything the table covers keeps the base size.
        for ([a, b, c], _) in QUASI_POINTS_TABLE {
            assert_eq!(
                point_size_scale([f32::from(a), f32::from(b), f32::from(c)]),
                1.0
            );
        }
        assert_eq!(point_size_scale([0.0; 3]), 1.0);
        assert_eq!(point_size_scale([-5.0, 0.5, 3.99]), 1.0);
        // Beyond 4 px the largest extent decides, in any order.
        assert_eq!(point_size_scale([6.0, 2.0, 1.0]), 1.5);
        assert_eq!(point_size_scale([1.0, 16.0, 12.0]), 4.0);
        assert_eq!(point_size_scale([12.0, 3.0, 0.5]), 3.0);
        // ... unless the square would outgrow the node's width 2α² across.
        assert_eq!(point_size_scale([30.0, 0.9, 0.1]), 1.0);
        assert!((point_size_scale([30.0, 1.8, 0.1]) - 2.0).abs() < 1e-6);
        assert!((point_size_scale([0.1, 2.7, 20.0]) - 3.0).abs() < 1e-6);
        // Continuous at the table's edge, monotone, capped.
        assert_eq!(point_size_scale([4.0, 4.0, 4.0]), 1.0);
        assert!(point_size_scale([4.01, 4.0, 1.0]) > 1.0);
        let mut last = 0.0;
        for i in 0..400 {
            let s = point_size_scale([i as f32 * 0.1, 20.0, 1.0]);
            assert!(s >= last);
            last = s;
        }
        assert_eq!(point_size_scale([32.0, 32.0, 1.0]), MAX_POINT_SIZE_SCALE);
        assert_eq!(point_size_scale([1e9, 1e9, 1.0]), MAX_POINT_SIZE_SCALE);
        assert_eq!(point_size_scale([f32::INFINITY; 3]), MAX_POINT_SIZE_SCALE);
        assert_eq!(point_size_scale([f32::NAN, 8.0, 8.0]), 2.0);
        assert_eq!(point_size_scale([f32::NAN; 3]), 1.0);
        // The scaled 1.8 px square spans the same share of the node as at 4 px.
        let alpha = 4.0 * 2.5;
        let s = point_size_scale([alpha, alpha, 0.1]);
        assert!((s * POINT_DIAMETER_PX / alpha - POINT_DIAMETER_PX / 4.0).abs() < 1e-6);
    }

    #[test]
    fn extents_follow_focal_length_over_depth() {
        // γF/z = 3.5 · 1000 / 350 = 10.
        let sigma = Vec3::new(0.16, 0.09, 0.01);
        let [a, b, c] = screen_extents_px(sigma, 1000.0, 350.0);
        assert!((a - 1.6).abs() < 1e-5 && (b - 0.9).abs() < 1e-5 && (c - 0.1).abs() < 1e-5);
        assert_eq!(screen_extents_px(sigma, 1000.0, 0.0), [f32::INFINITY; 3]);
        assert_eq!(screen_extents_px(sigma, 1000.0, -1.0), [f32::INFINITY; 3]);
        assert_eq!(
            screen_extents_px(sigma, 1000.0, f32::NAN),
            [f32::INFINITY; 3]
        );
        let node = SpNode {
            mu_p: Vec3::ZERO,
            frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_p: sigma,
            frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_n: glam::Vec2::splat(0.1),
            color: None,
        };
        assert_eq!(points_for_node(&node, 1000.0, 350.0), 2);
        // Twice as close: (3.2, 1.8, 0.2) px → row 4-2-1.
        assert_eq!(points_for_node(&node, 1000.0, 175.0), 10);
    }
}
