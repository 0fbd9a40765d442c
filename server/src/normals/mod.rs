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
    let t0 = std::time::Instant::now();
    let (graph, estimated, isolated) = knn::estimate(positions, normals, k);
    report.isolated = isolated;
    let t1 = std::time::Instant::now();
    report.estimated = estimated;
    report.orientation = orient::orient(positions, normals, &graph, &fixed, segments);
    eprintln!("TIMING knn {:?} orient {:?}", t1 - t0, t1.elapsed());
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
