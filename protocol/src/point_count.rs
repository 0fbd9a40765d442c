//! How many points to generate for a node (thesis §3.2.4, Table 3.1, "# quasi" column).
//!
//! A node is drawn out to γσ_p, so its screen extents are `αⁱ = γσ_pⁱ·F/z` pixels (F the focal
//! length in pixels, z the depth of μ_p). The extents are sorted descending, rounded up and
//! clamped to 1..=4, and the table gives the points that cover that ellipse when each point is
//! drawn 1.8 px wide. Nodes larger than 4 px (only when the camera is very close, typically
//! leaves that cannot split further) get more points in proportion to their projected area,
//! and larger ones only past a cap ([`point_draw`]); the thesis' rule, the 4 px count at the
//! base size, is [`table_draw`].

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

/// Most points a magnified node gets (nodes past 4 px, [`point_draw`]); past it the points
/// grow instead. It bounds a close-up's cost: with 1,024 (the quasi table's length) the bunny
/// at 1.5 radii in 1024² drew 2.1 M points for +0.3–0.9 dB over 256 (0.5 M points).
pub const MAX_MAGNIFIED_POINTS: u32 = 256;

// Every magnified point has its own quasi sample.
const _: () =
    assert!(MAX_MAGNIFIED_POINTS as usize <= crate::generate::unit_sample::QUASI_TABLE_LEN);

/// How many times the table's 4 px density of points a magnified node gets. The table's own
/// density leaves pepper holes once every node is past 4 px (a converged close-up): its
/// points are Gaussian, sparse at the rim where neighbouring nodes meet. Measured with
/// `cas-bench sweep --reference` on the bunny, armadillo and Venus from 1.2 to 6 radii at
/// 512², 1024² and 1920×1080: density 1 leaves up to 0.6 % of the surface as holes, 2 up to
/// 0.14 %, 3 at most 0.07 %.
pub const MAGNIFIED_DENSITY: f32 = 3.0;

/// Largest factor [`point_draw`] grows a point by, once a node has [`MAX_MAGNIFIED_POINTS`]:
/// a node some 60 px across or more (a leaf seen from far too close).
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

/// How one node is drawn this frame: [`PointDraw::count`] points, each
/// [`PointDraw::size_scale`] times the base 1.8 px.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointDraw {
    pub count: u32,
    pub size_scale: f32,
}

/// Points and point size for a node whose screen extents are `extents_px` (any order).
///
/// Up to 4 px this is Table 3.1 at the base size. Past it (§3.2.4 tabulates no more; a leaf
/// seen close up cannot split further) the count grows with the node's projected area,
/// `table(clamped) · max(1, α¹/4) · max(1, α²/4) · MAGNIFIED_DENSITY` (α¹ ≥ α² the two
/// largest extents), so the density of 1.8 px points per pixel is a fixed multiple of what
/// the table gives a 4 px node, and every point stays inside the node's Gaussian footprint: a magnified node is drawn with more small points, never as a few large
/// squares. Only past [`MAX_MAGNIFIED_POINTS`] do the points grow, by the square root of the
/// shortfall (area per point), capped at [`MAX_POINT_SIZE_SCALE`] and never wider than the
/// node is across its narrow axis (2α² at γσ, so a thin stray leaf stays a line).
///
/// The f32 operations are mirrored by `magnified_draw` in the client's cull.wgsl; keep them
/// in the same order. NaN extents count as 0 for the growth and +∞ gives the caps.
pub fn point_draw(extents_px: [f32; 3]) -> PointDraw {
    let table = points_for_extents(extents_px);
    let mut a = extents_px.map(|x| if x.is_nan() { 0.0 } else { x });
    a.sort_unstable_by(|x, y| y.total_cmp(x));
    let grow = |alpha: f32| (alpha / MAX_EXTENT_PX as f32).max(1.0);
    let density = if a[0] > MAX_EXTENT_PX as f32 {
        MAGNIFIED_DENSITY
    } else {
        1.0
    };
    let wanted = table as f32 * grow(a[0]) * grow(a[1]) * density;
    let count = wanted.ceil().min(MAX_MAGNIFIED_POINTS as f32) as u32;
    let shortfall = (wanted / count as f32).sqrt();
    let node_width = (2.0 * a[1] / POINT_DIAMETER_PX).max(1.0);
    let size_scale = shortfall.min(node_width).clamp(1.0, MAX_POINT_SIZE_SCALE);
    PointDraw { count, size_scale }
}

/// The thesis' rule, for comparison: Table 3.1's count clamped at 4 px, at the base size.
pub fn table_draw(extents_px: [f32; 3]) -> PointDraw {
    PointDraw {
        count: points_for_extents(extents_px),
        size_scale: 1.0,
    }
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

/// Points for `node` at `depth` with focal length `focal_px` (pixels), by [`point_draw`].
pub fn points_for_node(node: &SpNode, focal_px: f32, depth: f32) -> u32 {
    point_draw(screen_extents_px(node.sigma_p, focal_px, depth)).count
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
    fn magnified_nodes_get_more_points_not_larger_ones() {
        // Everything the table covers is the table at the base size.
        for ([a, b, c], n) in QUASI_POINTS_TABLE {
            let e = [f32::from(a), f32::from(b), f32::from(c)];
            assert_eq!(
                point_draw(e),
                PointDraw {
                    count: n,
                    size_scale: 1.0
                }
            );
            assert_eq!(table_draw(e), point_draw(e));
        }
        assert_eq!(
            point_draw([0.0; 3]),
            PointDraw {
                count: 1,
                size_scale: 1.0
            }
        );
        // Past 4 px the count grows with the projected area, at MAGNIFIED_DENSITY times the
        // table's density, in any order of the extents.
        assert_eq!(MAGNIFIED_DENSITY, 3.0);
        assert_eq!(point_draw([8.0, 4.0, 1.0]).count, 26 * 2 * 3);
        assert_eq!(point_draw([1.0, 4.0, 8.0]).count, 26 * 2 * 3);
        assert_eq!(point_draw([12.0, 3.0, 0.5]).count, 12 * 3 * 3);
        assert_eq!(point_draw([12.0, 3.0, 0.5]).size_scale, 1.0);
        // Points per pixel of projected area are a fixed multiple of a 4 px node's.
        for alpha in [5.0f32, 6.0, 7.0] {
            let d = point_draw([alpha, alpha, 0.5]);
            let per_px = d.count as f32 / (alpha * alpha);
            let want = MAGNIFIED_DENSITY * 26.0 / 16.0;
            assert!((per_px - want).abs() < 0.1, "{alpha}: {per_px}");
            assert_eq!(d.size_scale, 1.0);
        }
        // A thin stray leaf is a line of base-size points, not a row of blocks.
        let stray = point_draw([30.0, 1.0, 1.0]);
        assert_eq!(
            stray,
            PointDraw {
                count: 90,
                size_scale: 1.0
            }
        );
        // Monotone in every extent.
        let mut last = 0;
        for i in 0..600 {
            let d = point_draw([i as f32 * 0.1, 20.0, 1.0]);
            assert!(d.count >= last);
            last = d.count;
        }
        // Past the quasi table the points grow by the area shortfall, capped.
        let big = point_draw([16.0, 16.0, 1.0]);
        assert_eq!(big.count, MAX_MAGNIFIED_POINTS);
        let want = (26.0 * 4.0 * 4.0 * 3.0 / MAX_MAGNIFIED_POINTS as f32).sqrt();
        assert!((big.size_scale - want).abs() < 1e-5);
        let huge = point_draw([1e9, 1e9, 1.0]);
        assert_eq!(
            huge,
            PointDraw {
                count: MAX_MAGNIFIED_POINTS,
                size_scale: MAX_POINT_SIZE_SCALE
            }
        );
        assert_eq!(point_draw([f32::INFINITY; 3]), huge);
        // Never wider than the node across: a long thin leaf past the cap stays thin.
        let needle = point_draw([1e6, 2.7, 0.1]);
        assert_eq!(needle.count, MAX_MAGNIFIED_POINTS);
        assert!((needle.size_scale - 3.0).abs() < 1e-5);
        // NaN counts as the largest class for the table but as 0 for the growth.
        assert_eq!(
            point_draw([f32::NAN, 6.0, 4.0]),
            PointDraw {
                count: 54 * 3 * 3 / 2,
                size_scale: 1.0
            }
        );
        assert_eq!(
            point_draw([f32::NAN; 3]),
            PointDraw {
                count: 54,
                size_scale: 1.0
            }
        );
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
