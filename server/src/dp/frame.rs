//! From a symmetric shape tensor on an orthonormal tangent basis to the principal frame of a
//! DP (§2.2, §3.1.1): eigen-decomposition of the 2×2 tensor, ordering by |λ| (|λ_u| ≥ |λ_v|),
//! and the umbilic rule of §3.1.1.
//!
//! The tensor is the second fundamental form in the thesis' sign (II(t̂, t̂) = λ(t̂), positive
//! where the surface bends towards n̂, i.e. `dN = −II`).

use glam::DVec3;

/// Principal curvatures and directions of one surface point; `dir_u × dir_v = normal`.
#[derive(Clone, Copy, Debug)]
pub struct Principal {
    pub lambda_u: f64,
    pub lambda_v: f64,
    pub dir_u: DVec3,
    pub dir_v: DVec3,
    /// λ_u = λ_v (within tolerance): the directions came from the §3.1.1 axis rule.
    pub umbilic: bool,
}

/// Relative gap |λ_1 − λ_2| / |mean| below which a point counts as umbilic.
pub const UMBILIC_RELATIVE: f64 = 1e-4;

/// Principal frame of the tensor `[[a, b], [b, c]]` on the basis (e1, e2) with normal n.
/// `flat_curvature` is the |λ| below which a point is treated as flat (an umbilic with λ = 0
/// for the direction rule, its values kept).
pub fn principal_from_tensor(
    e1: DVec3,
    e2: DVec3,
    normal: DVec3,
    [a, b, c]: [f64; 3],
    flat_curvature: f64,
) -> Principal {
    let mean = 0.5 * (a + c);
    let half_gap = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (l1, l2) = (mean + half_gap, mean - half_gap);
    // Eigenvector of l1 at angle θ = ½ atan2(2b, a − c) in the (e1, e2) plane.
    let theta = 0.5 * (2.0 * b).atan2(a - c);
    let d1 = e1 * theta.cos() + e2 * theta.sin();
    let (lambda_u, lambda_v, mut dir_u) = if l1.abs() >= l2.abs() {
        (l1, l2, d1)
    } else {
        (l2, l1, normal.cross(d1))
    };
    let umbilic =
        2.0 * half_gap <= UMBILIC_RELATIVE * mean.abs() || lambda_u.abs() <= flat_curvature;
    if umbilic {
        dir_u = best_axis_projection(normal);
    }
    let dir_u = dir_u.normalize_or(e1);
    Principal {
        lambda_u,
        lambda_v,
        dir_u,
        dir_v: normal.cross(dir_u),
        umbilic,
    }
}

/// §3.1.1: "the best among the projections of the x, y and z axes onto the tangent plane" —
/// the longest projection, normalized.
pub fn best_axis_projection(normal: DVec3) -> DVec3 {
    let mut best = DVec3::X;
    let mut best_len = -1.0;
    for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
        let projected = axis - normal * axis.dot(normal);
        let len = projected.length_squared();
        if len > best_len {
            best_len = len;
            best = projected;
        }
    }
    best.normalize_or(normal.any_orthonormal_vector())
}

/// Solves the 2×2 symmetric eigenproblem and returns the eigenvalue pair (descending) — used
/// by tests and the coarse-DP fit.
pub fn tensor_eigenvalues([a, b, c]: [f64; 3]) -> (f64, f64) {
    let mean = 0.5 * (a + c);
    let half_gap = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (mean + half_gap, mean - half_gap)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_by_magnitude_and_keeps_handedness() {
        // λ = 0.5 along e1, −2 along e2: û must be ±e2 with λ_u = −2.
        let p = principal_from_tensor(DVec3::X, DVec3::Y, DVec3::Z, [0.5, 0.0, -2.0], 1e-9);
        assert!((p.lambda_u + 2.0).abs() < 1e-12 && (p.lambda_v - 0.5).abs() < 1e-12);
        assert!(p.dir_u.dot(DVec3::Y).abs() > 1.0 - 1e-12);
        assert!(p.dir_u.cross(p.dir_v).dot(DVec3::Z) > 1.0 - 1e-12);
        assert!(!p.umbilic);
    }

    #[test]
    fn umbilic_uses_the_best_axis() {
        let n = DVec3::new(0.1, 0.2, 1.0).normalize();
        let p = principal_from_tensor(
            n.any_orthonormal_pair().0,
            n.any_orthonormal_pair().1,
            n,
            [1.0, 0.0, 1.0],
            1e-9,
        );
        assert!(p.umbilic);
        // The x axis and y axis project almost fully; x has the smaller |x·n|.
        let expected = (DVec3::X - n * n.x).normalize();
        assert!((p.dir_u - expected).length() < 1e-12);
    }
}
