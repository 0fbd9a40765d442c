//! The same three measures for a bare point set that did not come from an archive (a peer
//! codec's decoded points, e.g. Draco's): each point to the nearest input point (the thesis
//! measure with whole-model matching), to that input point's tangent plane, and each input
//! point to the nearest decoded one.

use rayon::prelude::*;
use serde::Serialize;

use super::nearest::PointIndex;
use super::{EvalError, bbox_diagonal, plane_dist2, psnr_db};
use crate::import::PointCloud;

/// A point set against its input. Field names are part of the CLI's JSON contract.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointSetReport {
    pub points: usize,
    pub rms: f64,
    pub psnr_db: f64,
    pub rms_plane: f64,
    pub psnr_plane_db: f64,
    pub rms_reverse: f64,
    pub psnr_reverse_db: f64,
    /// Bounding-box diagonal of the input: the PSNR peak.
    pub peak: f64,
}

/// Measures `points` (in `input`'s frame: world minus `input.offset`) against `input`.
pub fn evaluate_point_set(
    input: &PointCloud,
    points: &[[f32; 3]],
) -> Result<PointSetReport, EvalError> {
    if input.positions.is_empty() || points.is_empty() {
        return Err(EvalError::EmptyInput);
    }
    let peak = bbox_diagonal(&input.positions);
    let whole = PointIndex::new(&input.positions);
    let (near, plane) = points
        .par_chunks(4096)
        .map(|chunk| {
            let mut sums = (0.0f64, 0.0f64);
            for g in chunk {
                let Some((q, d2)) = whole.nearest(g) else {
                    continue;
                };
                sums.0 += f64::from(d2);
                sums.1 += plane_dist2(&input.positions, &input.normals, q, g);
            }
            sums
        })
        .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let reverse = PointIndex::new(points).sum_nearest_dist2(&input.positions);
    let n = points.len() as f64;
    let (rms, rms_plane) = ((near / n).sqrt(), (plane / n).sqrt());
    let rms_reverse = (reverse / input.positions.len() as f64).sqrt();
    Ok(PointSetReport {
        points: points.len(),
        rms,
        psnr_db: psnr_db(peak, rms),
        rms_plane,
        psnr_plane_db: psnr_db(peak, rms_plane),
        rms_reverse,
        psnr_reverse_db: psnr_db(peak, rms_reverse),
        peak,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn grid(offset: [f64; 3], shift: f32) -> PointCloud {
        let mut positions = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                positions.push([i as f32 * 0.1 + shift, j as f32 * 0.1, 0.0]);
            }
        }
        PointCloud {
            offset,
            normals: vec![[0.0, 0.0, 1.0]; positions.len()],
            positions,
            colors: None,
            faces: None,
        }
    }

    #[test]
    fn the_input_itself_is_exact_and_an_offset_is_measured() {
        let input = grid([0.0; 3], 0.0);
        let r = evaluate_point_set(&input, &input.positions).unwrap();
        assert_eq!((r.rms, r.rms_plane, r.rms_reverse), (0.0, 0.0, 0.0));
        // Lifted 0.01 off the plane: every measure sees exactly 0.01.
        let lifted: Vec<[f32; 3]> = input.positions.iter().map(|p| [p[0], p[1], 0.01]).collect();
        let r = evaluate_point_set(&input, &lifted).unwrap();
        for rms in [r.rms, r.rms_plane, r.rms_reverse] {
            assert!((rms - 0.01).abs() < 1e-6, "{rms}");
        }
        // The same points imported with another offset are moved back before measuring.
        let moved = grid([1.0, 0.0, 0.0], -1.0);
        let back = crate::eval::positions_relative_to(&moved, input.offset);
        assert!(evaluate_point_set(&input, &back).unwrap().rms < 1e-6);
        assert!(evaluate_point_set(&input, &[]).is_err());
    }
}
