//! Rectangle sizes (§2.2, §3.1.2). Each DP first gets the rectangle its curvatures allow under
//! the ε and δ tolerances. Where samples are sparse for their curvature that rectangle leaves
//! gaps, so §3.1.2 enlarges it to the smallest origin-symmetric, (û, v̂)-aligned rectangle
//! holding the neighbourhood, projected onto τ_p.
//!
//! The thesis projects "the mid point of every incident edge along the average of its adjacent
//! triangle normals". This keeps those points and adds, per incident triangle, the edge
//! midpoints and the centroid projected orthographically (along n̂_p). The vertex's share of a
//! triangle (the quad vertex–midpoint–centroid–midpoint, one of the three that tile it) is the
//! convex hull of those points, so its orthographic projection — which is how the projection
//! set O(p) of §3.1.3 is defined — lies in the rectangle: before simplification no point of
//! the mesh is left uncovered. The box is widened by [`UNDERSAMPLING_MARGIN`] so points on
//! the shared quad borders are not lost to rounding.

use std::collections::HashMap;

use cas_protocol::dp::curvature_half_extents;
use glam::{DVec3, Vec3};

use super::samples::Samples;

/// Relative widening of the undersampling box.
pub const UNDERSAMPLING_MARGIN: f32 = 0.01;
/// Projection along an edge normal is skipped when it meets τ_p at a grazing angle (cos below).
const MIN_PROJECTION_COS: f64 = 0.2;

/// Sets every rectangle from the curvatures; returns nothing.
pub fn size_from_curvature(samples: &mut Samples, epsilon: f32, delta: f32) {
    for node in &mut samples.nodes {
        node.half_extent = curvature_half_extents(node.lambda_u, node.lambda_v, epsilon, delta);
    }
}

/// §3.1.2: enlarges rectangles to cover the incident triangles; returns how many grew.
pub fn fix_undersampling(samples: &mut Samples) -> usize {
    let positions: Vec<DVec3> = samples
        .nodes
        .iter()
        .map(|n| n.position.as_dvec3())
        .collect();
    // Sum of the normals of the triangles on each undirected edge.
    let mut edge_normals: HashMap<(u32, u32), DVec3> =
        HashMap::with_capacity(samples.faces.len() * 2);
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); samples.nodes.len()];
    for (f, face) in samples.faces.iter().enumerate() {
        let [a, b, c] = face.map(|i| positions[i as usize]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        for k in 0..3 {
            let (i, j) = (face[k], face[(k + 1) % 3]);
            *edge_normals.entry((i.min(j), i.max(j))).or_default() += normal;
            incident[face[k] as usize].push(f as u32);
        }
    }
    let mut grown = 0;
    for (p, faces) in incident.iter().enumerate() {
        let node = samples.nodes[p];
        let (origin, dir_u, dir_v) = (positions[p], node.dir_u.as_dvec3(), node.dir_v.as_dvec3());
        let normal = dir_u.cross(dir_v);
        let mut extent = [0.0f64; 2];
        let mut include = |point: DVec3| {
            let offset = point - origin;
            extent[0] = extent[0].max(offset.dot(dir_u).abs());
            extent[1] = extent[1].max(offset.dot(dir_v).abs());
        };
        for &f in faces {
            let face = samples.faces[f as usize];
            let centroid = face.iter().map(|&i| positions[i as usize]).sum::<DVec3>() / 3.0;
            include(centroid);
            for &other in face.iter().filter(|&&i| i as usize != p) {
                let mid = 0.5 * (origin + positions[other as usize]);
                include(mid);
                let key = ((p as u32).min(other), (p as u32).max(other));
                let along = edge_normals
                    .get(&key)
                    .copied()
                    .unwrap_or_default()
                    .normalize_or_zero();
                let cos = along.dot(normal);
                if cos.abs() > MIN_PROJECTION_COS {
                    // Where the line mid + t·along meets τ_p.
                    include(mid - along * ((mid - origin).dot(normal) / cos));
                }
            }
        }
        let wanted = extent.map(|e| e as f32 * (1.0 + UNDERSAMPLING_MARGIN));
        let rect = &mut samples.nodes[p].half_extent;
        if wanted[0] > rect[0] || wanted[1] > rect[1] {
            grown += 1;
            rect[0] = rect[0].max(wanted[0]);
            rect[1] = rect[1].max(wanted[1]);
        }
    }
    grown
}

/// Radius of the sphere around x_p that holds r_p (the rectangle's half diagonal).
pub fn rect_radius(half_extent: [f32; 2]) -> f32 {
    Vec3::new(half_extent[0], half_extent[1], 0.0).length()
}
