//! The correlations of a node's normals and colours with its positions (the off-diagonal
//! blocks of the unified 8-D Gaussian of §2.3.1, in the form `cas_protocol::generate::unified`
//! samples), estimated from the node's own points in its (decoded) frames.

use cas_protocol::generate::unified::UnifiedCoeffs;
use cas_protocol::sp::SpDecoder;
use cas_protocol::{ModelCodec, SpNode};
use glam::Vec3;
use rayon::prelude::*;

use super::{PcaMode, SpTree};
use crate::import::PointCloud;

/// Spreads below this (in a block's unit) carry no correlation worth keeping.
const MIN_SPREAD: f64 = 1e-9;

/// The log map of unit normal `n` about the frame's pole f³, in the (f¹, f²) plane: the
/// geodesic angle from the pole times the direction.
fn log_map(frame: &[Vec3; 3], n: Vec3) -> [f64; 2] {
    let (a, b) = (f64::from(n.dot(frame[0])), f64::from(n.dot(frame[1])));
    let c = f64::from(n.dot(frame[2])).clamp(-1.0, 1.0);
    let s = a.hypot(b);
    if s < 1e-12 {
        return [0.0; 2];
    }
    let theta = c.acos();
    [theta * a / s, theta * b / s]
}

/// Sample correlations of the columns of `block` (R values per point) with those of `z`.
fn correlations<const R: usize>(z: &[[f64; 3]], block: &[[f64; R]]) -> [[f32; 3]; R] {
    let n = z.len().max(1) as f64;
    let mean = |f: &dyn Fn(usize) -> f64| (0..z.len()).map(f).sum::<f64>() / n;
    let mz: [f64; 3] = std::array::from_fn(|j| mean(&|i| z[i][j]));
    let mb: [f64; R] = std::array::from_fn(|r| mean(&|i| block[i][r]));
    let sz: [f64; 3] = std::array::from_fn(|j| mean(&|i| (z[i][j] - mz[j]).powi(2)).sqrt());
    let sb: [f64; R] = std::array::from_fn(|r| mean(&|i| (block[i][r] - mb[r]).powi(2)).sqrt());
    std::array::from_fn(|r| {
        std::array::from_fn(|j| {
            if sz[j] < MIN_SPREAD || sb[r] < MIN_SPREAD {
                return 0.0;
            }
            let cov = mean(&|i| (z[i][j] - mz[j]) * (block[i][r] - mb[r]));
            (cov / (sz[j] * sb[r])) as f32
        })
    })
}

/// The correlations of the normals (and colours, when both the node and `colors` have them)
/// of the input points `points` with their positions, in `node`'s frames. Fewer than 3 points
/// carry none.
pub fn unified_coeffs(
    node: &SpNode,
    points: &[u32],
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    colors: Option<&[[u8; 3]]>,
) -> UnifiedCoeffs {
    if points.len() < 3 || normals.len() != positions.len() {
        return UnifiedCoeffs::SEPARATE;
    }
    let z: Vec<[f64; 3]> = points
        .iter()
        .map(|&p| {
            let d = Vec3::from(positions[p as usize]) - node.mu_p;
            node.frame_p.map(|f| f64::from(d.dot(f)))
        })
        .collect();
    let w: Vec<[f64; 2]> = points
        .iter()
        .map(|&p| log_map(&node.frame_n, Vec3::from(normals[p as usize])))
        .collect();
    let mut coeffs = UnifiedCoeffs {
        normal: correlations(&z, &w),
        color: [[0.0; 3]; 3],
    };
    if let (Some(color), Some(colors)) = (node.color, colors) {
        let q: Vec<[f64; 3]> = points
            .iter()
            .map(|&p| {
                let c = Vec3::from(colors[p as usize].map(|v| f32::from(v) / 255.0)) - color.mu_c;
                color.frame_c.map(|f| f64::from(c.dot(f)))
            })
            .collect();
        coeffs.color = correlations(&z, &q);
    }
    coeffs
}

/// A node whose correlations are all weaker than this stays separate: it would draw nearly
/// the same points for 4–10 more bytes.
pub const MIN_STORED_CORRELATION: f32 = 0.2;

/// The unified nodes of `tree` under `mode`, with correlations in the frames of the decoded
/// `records` (what clients generate from), estimated from each node's input points in `cloud`.
pub fn unified_nodes(
    tree: &SpTree,
    records: &[u8],
    codec: &ModelCodec,
    cloud: &PointCloud,
    mode: PcaMode,
) -> Vec<(u32, UnifiedCoeffs)> {
    let below_depth = match mode {
        PcaMode::Separate => return Vec::new(),
        PcaMode::Unified => u32::MAX,
        PcaMode::Hybrid { below_depth } => below_depth,
    };
    let decoder = SpDecoder::new(codec);
    let len = decoder.record_len();
    let depths = tree.depths();
    let colors = cloud.colors.as_deref().filter(|_| codec.has_color);
    (0..tree.len())
        .into_par_iter()
        .filter(|&i| !tree.is_leaf(i) && depths[i] < below_depth)
        .filter_map(|i| {
            let node = decoder.decode(records.get(i * len..(i + 1) * len)?).ok()?;
            let k = unified_coeffs(
                &node,
                tree.points_of(i),
                &cloud.positions,
                &cloud.normals,
                colors,
            );
            let strongest = k
                .normal
                .iter()
                .chain(&k.color)
                .flatten()
                .fold(0f32, |m, v| m.max(v.abs()));
            (strongest >= MIN_STORED_CORRELATION).then_some((i as u32, k))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use super::*;

    /// A patch of a sphere seen from its pole: the normal tilts with the position, exactly.
    #[test]
    fn a_curved_patch_has_normals_correlated_with_position() {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for i in 0..21 {
            for j in 0..21 {
                let (x, y) = ((i as f32 - 10.0) * 0.01, (j as f32 - 10.0) * 0.01);
                let n = Vec3::new(x, y, 1.0).normalize();
                positions.push(n.to_array());
                normals.push(n.to_array());
            }
        }
        let node = SpNode {
            mu_p: Vec3::new(0.0, 0.0, 1.0),
            frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_p: Vec3::new(0.06, 0.06, 0.001),
            frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_n: Vec2::new(0.06, 0.06),
            color: None,
        };
        let points: Vec<u32> = (0..positions.len() as u32).collect();
        let k = unified_coeffs(&node, &points, &positions, &normals, None);
        assert!(k.normal[0][0] > 0.99 && k.normal[1][1] > 0.99, "{k:?}");
        assert!(
            k.normal[0][1].abs() < 0.01 && k.normal[1][0].abs() < 0.01,
            "{k:?}"
        );
        assert_eq!(k.color, [[0.0; 3]; 3]);
        // Too few points: none.
        let few = unified_coeffs(&node, &points[..2], &positions, &normals, None);
        assert_eq!(few, UnifiedCoeffs::SEPARATE);
    }
}
