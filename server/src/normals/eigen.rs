//! Smallest eigenvector of a symmetric 3×3 matrix (the normal of a PCA neighbourhood), in
//! closed form: eigenvalues by the trigonometric method, then the eigenvector as the largest
//! cross product of two rows of A − λI. A general eigen-solver would be several times slower,
//! and this runs once per point of clouds with millions of points.

/// Symmetric matrix given by its upper triangle: a00, a01, a02, a11, a12, a22.
pub(crate) type SymMat3 = [f64; 6];

/// Eigenvalues in decreasing order.
pub(crate) fn eigenvalues(a: &SymMat3) -> [f64; 3] {
    let [a00, a01, a02, a11, a12, a22] = *a;
    let off = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    let (d0, d1, d2) = (a00 - q, a11 - q, a22 - q);
    let p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off;
    let p = (p2 / 6.0).sqrt();
    if !(p > 0.0) {
        return [q; 3];
    }
    // det((A − qI)/p) / 2, clamped against rounding.
    let det =
        d0 * (d1 * d2 - a12 * a12) - a01 * (a01 * d2 - a12 * a02) + a02 * (a01 * a12 - d1 * a02);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    [largest, 3.0 * q - largest - smallest, smallest]
}

/// Unit eigenvector for eigenvalue `lambda`, or `None` when it is not simple (a repeated
/// eigenvalue has no unique direction).
pub(crate) fn eigenvector(a: &SymMat3, lambda: f64) -> Option<[f64; 3]> {
    let [a00, a01, a02, a11, a12, a22] = *a;
    let r0 = [a00 - lambda, a01, a02];
    let r1 = [a01, a11 - lambda, a12];
    let r2 = [a02, a12, a22 - lambda];
    let candidates = [cross(r0, r1), cross(r0, r2), cross(r1, r2)];
    let scale = [r0, r1, r2]
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let best = candidates
        .into_iter()
        .max_by(|x, y| norm2(*x).total_cmp(&norm2(*y)))?;
    let len2 = norm2(best);
    // The rows span a plane only when the eigenvalue is simple; otherwise the crosses vanish.
    if !(len2 > 1e-20 * scale.powi(4)) || scale == 0.0 {
        return None;
    }
    let len = len2.sqrt();
    Some(best.map(|c| c / len))
}

/// Normal of a neighbourhood with covariance `cov`: the eigenvector of the smallest
/// eigenvalue; for line-like neighbourhoods (two small equal eigenvalues) any direction
/// perpendicular to the line. `None` for a single repeated point.
pub(crate) fn smallest_eigenvector(cov: &SymMat3) -> Option<[f64; 3]> {
    let [largest, _, smallest] = eigenvalues(cov);
    if let Some(v) = eigenvector(cov, smallest) {
        return Some(v);
    }
    let axis = eigenvector(cov, largest)?;
    // Any unit vector perpendicular to the line's axis.
    let helper = if axis[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let v = cross(axis, helper);
    let len = norm2(v).sqrt();
    Some(v.map(|c| c / len))
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm2(v: [f64; 3]) -> f64 {
    v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_normal_is_found() {
        // Points spread in the plane z = 0.3 x give covariance with normal ∝ (-0.3, 0, 1).
        let mut cov = [0.0; 6];
        let pts: Vec<[f64; 3]> = (0..50)
            .map(|i| {
                let (x, y) = ((i % 7) as f64 - 3.0, (i / 7) as f64 - 3.5);
                [x, y, 0.3 * x]
            })
            .collect();
        let mean = pts.iter().fold([0.0; 3], |m, p| {
            [m[0] + p[0] / 50.0, m[1] + p[1] / 50.0, m[2] + p[2] / 50.0]
        });
        for p in &pts {
            let d = [p[0] - mean[0], p[1] - mean[1], p[2] - mean[2]];
            cov = [
                cov[0] + d[0] * d[0],
                cov[1] + d[0] * d[1],
                cov[2] + d[0] * d[2],
                cov[3] + d[1] * d[1],
                cov[4] + d[1] * d[2],
                cov[5] + d[2] * d[2],
            ];
        }
        let n = smallest_eigenvector(&cov).unwrap();
        let expected = [-0.3 / 1.09f64.sqrt(), 0.0, 1.0 / 1.09f64.sqrt()];
        let dot = n[0] * expected[0] + n[1] * expected[1] + n[2] * expected[2];
        assert!(dot.abs() > 1.0 - 1e-9, "normal {n:?}");
    }

    #[test]
    fn eigenvalues_of_diagonal_matrix() {
        let ev = eigenvalues(&[2.0, 0.0, 0.0, 5.0, 0.0, 1.0]);
        assert!(
            (ev[0] - 5.0).abs() < 1e-12
                && (ev[1] - 2.0).abs() < 1e-12
                && (ev[2] - 1.0).abs() < 1e-12
        );
        assert_eq!(
            smallest_eigenvector(&[2.0, 0.0, 0.0, 5.0, 0.0, 1.0]).map(|v| v[2].abs()),
            Some(1.0)
        );
    }

    #[test]
    fn line_and_point_neighbourhoods() {
        // All variance along x: any normal perpendicular to x will do.
        let n = smallest_eigenvector(&[4.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(n[0].abs() < 1e-12);
        assert!(smallest_eigenvector(&[0.0; 6]).is_none());
    }
}
