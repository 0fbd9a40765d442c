//! Per-vertex principal curvatures of a triangle mesh (§3.1.1). The thesis uses Taubin's 1995
//! operator; this uses Rusinkiewicz's 2004 per-face tensor estimate instead, which is better
//! conditioned on irregular meshes:
//!
//! 1. vertex normals with Max's (1999) weights `(a × b) / (|a|² |b|²)` per corner;
//! 2. per face, the 2×2 tensor dN in a face frame from the three edges and the normal
//!    differences along them (least squares, 6 equations, 3 unknowns);
//! 3. per vertex, each incident face's tensor re-expressed in the vertex's tangent frame (the
//!    frame rotated into the face plane) and averaged with mixed Voronoi corner areas
//!    (Meyer et al. 2003);
//! 4. eigen-decomposition and the umbilic rule ([`super::frame`]).
//!
//! Degenerate faces (repeated index, area ~0) are skipped; vertices no valid face touches
//! (isolated, or only on degenerate faces) get no DP. Non-manifold edges need no special case:
//! every step is per face or per corner.

use glam::{DQuat, DVec3};
use nalgebra::{Matrix3, Vector3};

use super::error::DpError;
use super::frame::{Principal, principal_from_tensor};

/// Curvature of every vertex; `None` where the vertex has no valid face or normal.
#[derive(Clone, Debug)]
pub struct MeshCurvature {
    pub normals: Vec<DVec3>,
    pub principal: Vec<Option<Principal>>,
    /// Faces that took part (non-degenerate), in input order.
    pub faces: Vec<[u32; 3]>,
    pub degenerate_faces: usize,
}

/// A face counts as degenerate below this area relative to its longest edge squared.
const DEGENERATE_FACE: f64 = 1e-12;

pub fn mesh_curvature(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    flat_curvature: f64,
) -> Result<MeshCurvature, DpError> {
    if let Some(bad) = positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(DpError::Mesh(format!(
            "vertex {bad} has a non-finite coordinate"
        )));
    }
    let vertex_count = positions.len();
    if let Some((f, face)) = faces
        .iter()
        .enumerate()
        .find(|(_, face)| face.iter().any(|&i| i as usize >= vertex_count))
    {
        return Err(DpError::Mesh(format!(
            "face {f} {face:?} refers past the {vertex_count} vertices"
        )));
    }
    let points: Vec<DVec3> = positions
        .iter()
        .map(|p| DVec3::new(p[0].into(), p[1].into(), p[2].into()))
        .collect();
    let mut good = Vec::with_capacity(faces.len());
    for face in faces {
        let [a, b, c] = face.map(|i| points[i as usize]);
        let longest = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared());
        let doubled_area = (b - a).cross(c - a).length();
        let distinct = face[0] != face[1] && face[1] != face[2] && face[0] != face[2];
        if distinct && doubled_area > DEGENERATE_FACE * longest && doubled_area.is_finite() {
            good.push(*face);
        }
    }
    let degenerate_faces = faces.len() - good.len();
    let normals = vertex_normals(&points, &good);
    let mut tensor_sum = vec![[0.0f64; 3]; vertex_count];
    let mut weight_sum = vec![0.0f64; vertex_count];
    let frames: Vec<(DVec3, DVec3)> = normals.iter().map(|n| n.any_orthonormal_pair()).collect();
    for face in &good {
        let corners = face.map(|i| points[i as usize]);
        let corner_normals = face.map(|i| normals[i as usize]);
        if corner_normals.contains(&DVec3::ZERO) {
            continue;
        }
        let Some((t, b, face_normal, dn)) = face_tensor(corners, corner_normals) else {
            continue;
        };
        let areas = corner_areas(corners);
        for (k, &vertex) in face.iter().enumerate() {
            let v = vertex as usize;
            let rotation = DQuat::from_rotation_arc(normals[v], face_normal);
            let (eu, ev) = frames[v];
            let (ru, rv) = (rotation * eu, rotation * ev);
            let w1 = [ru.dot(t), ru.dot(b)];
            let w2 = [rv.dot(t), rv.dot(b)];
            let form = |x: [f64; 2], y: [f64; 2]| {
                x[0] * (dn[0] * y[0] + dn[1] * y[1]) + x[1] * (dn[1] * y[0] + dn[2] * y[1])
            };
            // II = −dN in the thesis' sign.
            let entry = [-form(w1, w1), -form(w1, w2), -form(w2, w2)];
            for (sum, value) in tensor_sum[v].iter_mut().zip(entry) {
                *sum += areas[k] * value;
            }
            weight_sum[v] += areas[k];
        }
    }
    let principal = (0..vertex_count)
        .map(|v| {
            if weight_sum[v] <= 0.0 || normals[v] == DVec3::ZERO {
                return None;
            }
            let tensor = tensor_sum[v].map(|x| x / weight_sum[v]);
            tensor.iter().all(|x| x.is_finite()).then(|| {
                let (eu, ev) = frames[v];
                principal_from_tensor(eu, ev, normals[v], tensor, flat_curvature)
            })
        })
        .collect();
    Ok(MeshCurvature {
        normals,
        principal,
        faces: good,
        degenerate_faces,
    })
}

/// Max-weighted vertex normals; zero for vertices without a valid face (or whose weights
/// cancel), which then get no DP.
fn vertex_normals(points: &[DVec3], faces: &[[u32; 3]]) -> Vec<DVec3> {
    let mut sums = vec![DVec3::ZERO; points.len()];
    for face in faces {
        for k in 0..3 {
            let (i, j, l) = (
                face[k] as usize,
                face[(k + 1) % 3] as usize,
                face[(k + 2) % 3] as usize,
            );
            let (a, b) = (points[j] - points[i], points[l] - points[i]);
            let denom = a.length_squared() * b.length_squared();
            if denom > 0.0 {
                sums[i] += a.cross(b) / denom;
            }
        }
    }
    sums.into_iter().map(|n| n.normalize_or_zero()).collect()
}

/// Least-squares dN of one face: returns the face frame (t, b, n_f) and the tensor
/// (a, b, c) = [[a, b], [b, c]] with dN(e) ≈ Δn along each edge.
fn face_tensor(p: [DVec3; 3], n: [DVec3; 3]) -> Option<(DVec3, DVec3, DVec3, [f64; 3])> {
    let edges = [p[2] - p[1], p[0] - p[2], p[1] - p[0]];
    let dns = [n[2] - n[1], n[0] - n[2], n[1] - n[0]];
    let face_normal = (p[1] - p[0]).cross(p[2] - p[0]).try_normalize()?;
    let t = edges[0].try_normalize()?;
    let b = face_normal.cross(t);
    let mut ata = Matrix3::<f64>::zeros();
    let mut aty = Vector3::<f64>::zeros();
    for (e, dn) in edges.iter().zip(&dns) {
        let (et, eb) = (e.dot(t), e.dot(b));
        // Rows (et, eb, 0)·x = dn·t and (0, et, eb)·x = dn·b.
        for (row, rhs) in [
            (Vector3::new(et, eb, 0.0), dn.dot(t)),
            (Vector3::new(0.0, et, eb), dn.dot(b)),
        ] {
            ata += row * row.transpose();
            aty += row * rhs;
        }
    }
    let x = ata.cholesky()?.solve(&aty);
    x.iter()
        .all(|v| v.is_finite())
        .then_some((t, b, face_normal, [x[0], x[1], x[2]]))
}

/// Mixed Voronoi areas of the three corners (Meyer et al.): the Voronoi region when the
/// triangle is not obtuse, else half the area to the obtuse corner and a quarter to the others.
fn corner_areas(p: [DVec3; 3]) -> [f64; 3] {
    let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
    let angle_cos = |k: usize| {
        let (a, b) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
        a.dot(b)
    };
    if let Some(obtuse) = (0..3).find(|&k| angle_cos(k) < 0.0) {
        let mut out = [0.25 * area; 3];
        out[obtuse] = 0.5 * area;
        return out;
    }
    let cot = |k: usize| {
        let (a, b) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
        a.dot(b) / a.cross(b).length().max(f64::MIN_POSITIVE)
    };
    // Corner k: (|k,k+1|² cot(k+2) + |k,k+2|² cot(k+1)) / 8.
    let mut out = [0.0; 3];
    for (k, slot) in out.iter_mut().enumerate() {
        let (j, l) = ((k + 1) % 3, (k + 2) % 3);
        *slot = ((p[j] - p[k]).length_squared() * cot(l) + (p[l] - p[k]).length_squared() * cot(j))
            / 8.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_areas_sum_to_the_area() {
        for p in [
            [DVec3::ZERO, DVec3::X, DVec3::Y],
            [
                DVec3::ZERO,
                DVec3::new(3.0, 0.0, 0.0),
                DVec3::new(0.2, 0.3, 0.0),
            ],
            [DVec3::ZERO, DVec3::X, DVec3::new(0.5, 0.8, 0.1)],
        ] {
            let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
            let sum: f64 = corner_areas(p).iter().sum();
            assert!(
                (sum - area).abs() < 1e-12 * area.max(1.0),
                "{sum} vs {area}"
            );
        }
    }

    #[test]
    fn bad_meshes_are_errors_or_skipped() {
        let positions = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [5.0, 5.0, 5.0],
        ];
        assert!(mesh_curvature(&positions, &[[0, 1, 7]], 1e-9).is_err());
        let nan = [[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(mesh_curvature(&nan, &[[0, 1, 2]], 1e-9).is_err());
        // A zero-area face and a repeated index are skipped; vertex 3 is isolated.
        let out = mesh_curvature(&positions, &[[0, 1, 2], [0, 0, 1], [0, 1, 1]], 1e-9).unwrap();
        assert_eq!(out.degenerate_faces, 2);
        assert!(out.principal[3].is_none());
        assert!(out.principal[0].is_some());
    }
}
