//! Small symmetric eigenproblems (3×3 and 2×2) and orthonormal-frame helpers for the per-node
//! PCA. Written out rather than taken from nalgebra because the builder solves millions of them
//! and a fixed 3×3 cyclic Jacobi in f64 is both fast and exact to rounding.

use glam::{DVec2, DVec3};

/// Eigen-decomposition of a symmetric 3×3 matrix: `values` descending, `vectors[i]` the unit
/// eigenvector of `values[i]`, and `vectors` right-handed (`v0 × v1 = v2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eigen3 {
    pub values: [f64; 3],
    pub vectors: [DVec3; 3],
}

/// Cyclic Jacobi rotations on the symmetric matrix `m` (row-major, only symmetric use).
/// Non-finite input gives the identity frame with zero variances instead of looping.
pub fn sym_eigen3(m: [[f64; 3]; 3]) -> Eigen3 {
    let mut a = m;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if !a.iter().flatten().all(|x| x.is_finite()) {
        return Eigen3 {
            values: [0.0; 3],
            vectors: [DVec3::X, DVec3::Y, DVec3::Z],
        };
    }
    for _sweep in 0..24 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-26 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = a[p][q];
            if apq == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
            // Smaller root of t² + 2θt − 1 = 0 (rotation angle ≤ π/4), guarded for huge θ.
            let t = if theta.abs() > 1e150 {
                0.5 / theta
            } else {
                theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
            };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            a[p] = std::array::from_fn(|k| c * row_p[k] - s * row_q[k]);
            a[q] = std::array::from_fn(|k| s * row_p[k] + c * row_q[k]);
            for row in v.iter_mut() {
                let (vkp, vkq) = (row[p], row[q]);
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| a[j][j].total_cmp(&a[i][i]));
    let column = |i: usize| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize_or(DVec3::X);
    let v0 = column(order[0]);
    let v1 = orthonormal_to(column(order[1]), v0);
    Eigen3 {
        values: order.map(|i| a[i][i]),
        vectors: [v0, v1, v0.cross(v1)],
    }
}

/// Eigen-decomposition of the symmetric 2×2 matrix [[a, b], [b, c]]: values descending and the
/// unit eigenvector of the larger one (the other is its perpendicular).
pub fn sym_eigen2(a: f64, b: f64, c: f64) -> ([f64; 2], DVec2) {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return ([0.0, 0.0], DVec2::X);
    }
    let half_trace = 0.5 * (a + c);
    let radius = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    (
        [half_trace + radius, half_trace - radius],
        DVec2::new(angle.cos(), angle.sin()),
    )
}

/// `v` made unit and perpendicular to the unit vector `axis`; any perpendicular if `v` is
/// (nearly) parallel to it.
pub fn orthonormal_to(v: DVec3, axis: DVec3) -> DVec3 {
    let projected = v - axis * v.dot(axis);
    if projected.length_squared() > 1e-20 {
        projected.normalize()
    } else {
        tangent_basis(axis)[0]
    }
}

/// Two unit vectors (e1, e2) with e1 × e2 = `n` for the unit vector `n` (Duff et al. 2017,
/// "Building an orthonormal basis, revisited"), continuous everywhere except n.z = 0⁻.
pub fn tangent_basis(n: DVec3) -> [DVec3; 2] {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    [
        DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        DVec3::new(b, sign + n.y * n.y * a, -n.y),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_decomposition(m: [[f64; 3]; 3]) {
        let e = sym_eigen3(m);
        assert!(e.values[0] >= e.values[1] && e.values[1] >= e.values[2]);
        for (value, vector) in e.values.iter().zip(e.vectors) {
            let mv = DVec3::new(
                m[0][0] * vector.x + m[0][1] * vector.y + m[0][2] * vector.z,
                m[1][0] * vector.x + m[1][1] * vector.y + m[1][2] * vector.z,
                m[2][0] * vector.x + m[2][1] * vector.y + m[2][2] * vector.z,
            );
            assert!(
                (mv - vector * *value).length() < 1e-9 * (1.0 + value.abs()),
                "{m:?}"
            );
        }
        assert!((e.vectors[0].cross(e.vectors[1]) - e.vectors[2]).length() < 1e-12);
        assert!(e.vectors[0].dot(e.vectors[1]).abs() < 1e-12);
    }

    #[test]
    fn jacobi_diagonalizes() {
        check_decomposition([[2.0, 1.0, 0.5], [1.0, 3.0, -0.2], [0.5, -0.2, 1.0]]);
        check_decomposition([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        check_decomposition([[0.0; 3]; 3]);
        check_decomposition([[1e-12, 1e-13, 0.0], [1e-13, 4e6, 2e6], [0.0, 2e6, 1e6]]);
        check_decomposition([[5.0, 5.0, 5.0], [5.0, 5.0, 5.0], [5.0, 5.0, 5.0]]);
    }

    #[test]
    fn eigen2_major_axis() {
        let (values, axis) = sym_eigen2(1.0, 1.0, 1.0);
        assert!((values[0] - 2.0).abs() < 1e-12 && values[1].abs() < 1e-12);
        assert!((axis.x - axis.y).abs() < 1e-12);
    }

    #[test]
    fn tangent_basis_is_right_handed() {
        for n in [
            DVec3::Z,
            -DVec3::Z,
            DVec3::X,
            DVec3::new(0.3, -0.4, 0.5).normalize(),
        ] {
            let [e1, e2] = tangent_basis(n);
            assert!((e1.cross(e2) - n).length() < 1e-12);
            assert!(e1.dot(n).abs() < 1e-12 && (e1.length() - 1.0).abs() < 1e-12);
        }
    }
}
