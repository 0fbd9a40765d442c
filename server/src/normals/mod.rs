//! Normal estimation for imported models. Meshes get area-weighted vertex normals; points
//! without a normal (point clouds, unreferenced mesh vertices) get the smallest principal axis
//! of their k nearest neighbours, whose signs are then made consistent by propagation over the
//! kNN graph (see [`orient`]). Normals that came with the file are kept as they are.
//!
//! Sign rules per input ([`Orientation`]): objects and most scans point away from the centroid
//! of their connected part; airborne LIDAR (wide and low) points up, toward the aircraft;
//! range scans with a known pose point back toward their scanner.

mod eigen;
mod grid;
mod knn;
mod mesh;
mod orient;

use std::ops::Range;

pub use orient::OrientStats;

/// How the sign of an estimated normal is chosen for a run of points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Orientation {
    /// Away from the centroid of the connected part (one seed per part, then propagation).
    Outward,
    /// Toward +z (airborne LIDAR: the scanner is above).
    Up,
    /// Toward the given direction, in model coordinates (back toward a range scanner).
    Toward([f32; 3]),
}

/// A run of points sharing one sign rule. Points outside every segment use `Outward`.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub range: Range<usize>,
    pub orientation: Orientation,
}

/// Where each normal came from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NormalReport {
    /// Normals given with the input and kept.
    pub given: usize,
    /// Area-weighted normals from mesh faces.
    pub from_faces: usize,
    /// kNN PCA estimates.
    pub estimated: usize,
    /// Isolated points whose neighbours were searched on coarser grid levels.
    pub isolated: usize,
    /// Queries the grid left (points far from everything, or inside clusters too dense for
    /// it), answered by whole-cloud scans or, when many, by a kd-tree.
    pub leftover_queries: usize,
    /// How the estimated normals were oriented.
    pub orientation: OrientStats,
}

/// Default neighbourhood size for PCA normals.
pub const DEFAULT_K: usize = 16;

/// Completes `normals` (resized to one per point; a zero vector means "unknown"): keeps the
/// nonzero ones, fills mesh vertices from `faces`, and estimates and orients the rest with
/// `k` nearest neighbours.
pub fn fill_normals(
    positions: &[[f32; 3]],
    normals: &mut Vec<[f32; 3]>,
    faces: Option<&[[u32; 3]]>,
    segments: &[Segment],
    k: usize,
) -> NormalReport {
    normals.resize(positions.len(), [0.0; 3]);
    let mut report = NormalReport {
        given: normals.iter().filter(|n| **n != [0.0; 3]).count(),
        ..NormalReport::default()
    };
    if let Some(faces) = faces {
        report.from_faces = mesh::fill_area_weighted(positions, faces, normals);
    }
    if report.given + report.from_faces == positions.len() {
        return report;
    }
    let fixed: Vec<bool> = normals.iter().map(|n| *n != [0.0; 3]).collect();
    let knn_start = std::time::Instant::now();
    let (graph, estimated, counts) = knn::estimate(positions, normals, k);
    report.isolated = counts.isolated;
    report.leftover_queries = counts.leftover_queries;
    let orient_start = std::time::Instant::now();
    report.estimated = estimated;
    report.orientation = orient::orient(positions, normals, &graph, &fixed, segments);
    tracing::debug!(
        knn_s = (orient_start - knn_start).as_secs_f64(),
        orient_s = orient_start.elapsed().as_secs_f64(),
        "normals estimated and oriented"
    );
    report
}

/// kNN normals for a bare point set (no faces, no given normals), oriented by one rule.
pub fn estimate_normals(
    positions: &[[f32; 3]],
    k: usize,
    orientation: Orientation,
) -> Vec<[f32; 3]> {
    let mut normals = Vec::new();
    let segments = [Segment {
        range: 0..positions.len(),
        orientation,
    }];
    fill_normals(positions, &mut normals, None, &segments, k);
    normals
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points spread evenly over the unit sphere (Fibonacci lattice).
    fn sphere(n: usize) -> Vec<[f32; 3]> {
        let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f32;
                [r * a.cos(), r * a.sin(), z]
            })
            .collect()
    }

    #[test]
    fn sphere_normals_point_outward() {
        let points = sphere(4000);
        let normals = estimate_normals(&points, DEFAULT_K, Orientation::Outward);
        for (p, n) in points.iter().zip(&normals) {
            let radial = p[0] * n[0] + p[1] * n[1] + p[2] * n[2];
            assert!(radial > 0.95, "point {p:?} normal {n:?}");
        }
    }

    #[test]
    fn terrain_normals_point_up_and_toward_a_scanner() {
        let terrain: Vec<[f32; 3]> = (0..6400)
            .map(|i| {
                let (x, y) = ((i % 80) as f32, (i / 80) as f32);
                [x, y, 3.0 * (x * 0.1).sin() * (y * 0.13).cos()]
            })
            .collect();
        let up = estimate_normals(&terrain, DEFAULT_K, Orientation::Up);
        assert!(up.iter().all(|n| n[2] > 0.5), "some normals point down");
        let down = estimate_normals(&terrain, DEFAULT_K, Orientation::Toward([0.0, 0.0, -1.0]));
        assert!(down.iter().all(|n| n[2] < -0.5), "some normals point up");
    }

    #[test]
    fn given_normals_are_kept_and_mesh_normals_follow_the_winding() {
        let positions = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [5.0, 5.0, 5.0],
        ];
        let mut normals = vec![[0.0; 3], [0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]];
        let faces = [[0, 2, 1]];
        let report = fill_normals(&positions, &mut normals, Some(&faces), &[], DEFAULT_K);
        assert_eq!(
            (report.given, report.from_faces, report.estimated),
            (1, 3, 0)
        );
        assert_eq!(normals[..3], [[0.0, 0.0, -1.0]; 3]);
        assert_eq!(normals[3], [1.0, 0.0, 0.0]);
    }
}
