//! Bicubic Bezier patches and their exact differential geometry (§3.1.1: "standard techniques
//! of differential geometry"): position and derivatives up to second order from the Bernstein
//! basis, the first (E, F, G) and second (L, M, N) fundamental forms, and from them the
//! principal curvatures and directions. All in f64.

use glam::DVec3;

use super::frame::{Principal, principal_from_tensor};

/// One bicubic patch: `control[4 r + c]` is control point (r, c); r goes with u, c with v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BezierPatch {
    pub control: [[f64; 3]; 16],
}

/// Position and partial derivatives of a patch at (u, v).
#[derive(Clone, Copy, Debug)]
pub struct PatchJet {
    pub position: DVec3,
    pub du: DVec3,
    pub dv: DVec3,
    pub duu: DVec3,
    pub duv: DVec3,
    pub dvv: DVec3,
}

/// Differential geometry of a patch point.
#[derive(Clone, Copy, Debug)]
pub struct PatchPoint {
    pub position: DVec3,
    /// n̂ = normalize(S_u × S_v).
    pub normal: DVec3,
    pub principal: Principal,
    /// Parameters actually evaluated (moved inwards at a collapsed edge).
    pub uv: [f64; 2],
}

/// Bernstein cubic basis and its first two derivatives at t.
fn bernstein(t: f64) -> [[f64; 4]; 3] {
    let s = 1.0 - t;
    [
        [s * s * s, 3.0 * t * s * s, 3.0 * t * t * s, t * t * t],
        [
            -3.0 * s * s,
            3.0 * s * s - 6.0 * t * s,
            6.0 * t * s - 3.0 * t * t,
            3.0 * t * t,
        ],
        [6.0 * s, 18.0 * t - 12.0, 6.0 - 18.0 * t, 6.0 * t],
    ]
}

/// |S_u × S_v| below this (relative to |S_u||S_v| + scale²) marks a collapsed point.
const DEGENERATE_JACOBIAN: f64 = 1e-10;

impl BezierPatch {
    pub fn jet(&self, u: f64, v: f64) -> PatchJet {
        let bu = bernstein(u);
        let bv = bernstein(v);
        let sum = |iu: usize, iv: usize| {
            let mut acc = DVec3::ZERO;
            for (row, weight_u) in self.control.chunks_exact(4).zip(bu[iu]) {
                for (point, weight_v) in row.iter().zip(bv[iv]) {
                    acc += DVec3::from(*point) * (weight_u * weight_v);
                }
            }
            acc
        };
        PatchJet {
            position: sum(0, 0),
            du: sum(1, 0),
            dv: sum(0, 1),
            duu: sum(2, 0),
            duv: sum(1, 1),
            dvv: sum(0, 2),
        }
    }

    pub fn position(&self, u: f64, v: f64) -> DVec3 {
        self.jet(u, v).position
    }

    /// Largest distance between control points: the patch's length scale.
    pub fn scale(&self) -> f64 {
        let lo = self
            .control
            .iter()
            .fold(DVec3::splat(f64::INFINITY), |m, p| m.min(DVec3::from(*p)));
        let hi = self
            .control
            .iter()
            .fold(DVec3::splat(f64::NEG_INFINITY), |m, p| {
                m.max(DVec3::from(*p))
            });
        (hi - lo).length()
    }

    /// Exact principal curvatures at (u, v). Where the patch collapses (the teapot's lid and
    /// bottom have an edge of four equal control points, S_u × S_v = 0) the point is evaluated
    /// at the nearest parameters towards the patch centre where the Jacobian is regular
    /// (steps of 10⁻⁶ … 10⁻², the limit the surface takes there). `None` if nothing regular
    /// is found (a patch collapsed to a curve or point).
    pub fn principal_at(&self, u: f64, v: f64, flat_curvature: f64) -> Option<PatchPoint> {
        let scale = self.scale().max(f64::MIN_POSITIVE);
        for step in [0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2] {
            let uv = [u + (0.5 - u) * step * 2.0, v + (0.5 - v) * step * 2.0];
            let jet = self.jet(uv[0], uv[1]);
            let cross = jet.du.cross(jet.dv);
            if cross.length()
                > DEGENERATE_JACOBIAN * (jet.du.length() * jet.dv.length() + scale * scale)
            {
                return Some(principal_of_jet(&jet, flat_curvature, uv));
            }
        }
        None
    }
}

/// Principal frame from the fundamental forms of a regular jet.
pub fn principal_of_jet(jet: &PatchJet, flat_curvature: f64, uv: [f64; 2]) -> PatchPoint {
    let normal = jet.du.cross(jet.dv).normalize();
    // Second fundamental form in parameter coordinates (thesis sign: II = S_xx · n̂).
    let (l, m, n) = (
        jet.duu.dot(normal),
        jet.duv.dot(normal),
        jet.dvv.dot(normal),
    );
    // Orthonormal tangent basis and the Jacobian J from (u, v) to it.
    let e1 = jet.du.normalize();
    let e2 = normal.cross(e1);
    let (j11, j12, j21, j22) = (
        jet.du.dot(e1),
        jet.dv.dot(e1),
        jet.du.dot(e2),
        jet.dv.dot(e2),
    );
    let det = j11 * j22 - j12 * j21;
    // J⁻¹ = [[j22, −j12], [−j21, j11]] / det; tensor in (e1, e2) is J⁻ᵀ II J⁻¹ (symmetric,
    // the same operator as I⁻¹ II on the parameter plane).
    let inv = [[j22 / det, -j12 / det], [-j21 / det, j11 / det]];
    let second = [[l, m], [m, n]];
    let mut tensor = [[0.0f64; 2]; 2];
    for (i, row) in tensor.iter_mut().enumerate() {
        for (j, slot) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for p in 0..2 {
                for q in 0..2 {
                    acc += inv[p][i] * second[p][q] * inv[q][j];
                }
            }
            *slot = acc;
        }
    }
    let principal = principal_from_tensor(
        e1,
        e2,
        normal,
        [
            tensor[0][0],
            0.5 * (tensor[0][1] + tensor[1][0]),
            tensor[1][1],
        ],
        flat_curvature,
    );
    PatchPoint {
        position: jet.position,
        normal,
        principal,
        uv,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bicubic patch of a degree-2 height field z = f(x, y) over [0,1]²: exact, since the
    /// Bezier control net of a polynomial of degree ≤ 3 per variable is its blossom.
    pub fn height_patch(f: impl Fn(f64, f64) -> f64) -> BezierPatch {
        // For x = u the control abscissae are r/3; control heights come from solving the
        // tensor Bernstein interpolation at the 4×4 grid of Greville-like nodes.
        let nodes = [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0];
        let basis = nodes.map(|t| bernstein(t)[0]);
        // Invert the 4×4 Bernstein collocation matrix by Gauss-Jordan.
        let mut a = [[0.0f64; 8]; 4];
        for i in 0..4 {
            a[i][..4].copy_from_slice(&basis[i]);
            a[i][4 + i] = 1.0;
        }
        for col in 0..4 {
            let pivot = a[col][col];
            for x in &mut a[col] {
                *x /= pivot;
            }
            let pivot_row = a[col];
            for (row, values) in a.iter_mut().enumerate() {
                if row != col {
                    let factor = values[col];
                    for (x, p) in values.iter_mut().zip(pivot_row) {
                        *x -= factor * p;
                    }
                }
            }
        }
        let inv = |i: usize, j: usize| a[i][4 + j];
        let mut control = [[0.0; 3]; 16];
        for r in 0..4 {
            for c in 0..4 {
                let mut z = 0.0;
                for i in 0..4 {
                    for j in 0..4 {
                        z += inv(r, i) * inv(c, j) * f(nodes[i], nodes[j]);
                    }
                }
                control[4 * r + c] = [r as f64 / 3.0, c as f64 / 3.0, z];
            }
        }
        BezierPatch { control }
    }

    #[test]
    fn paraboloid_patch_has_its_exact_curvature() {
        // z = x² + 2y² − xy: at (x, y) = (0.5, 0.5) shape from the Monge formulas.
        let patch = height_patch(|x, y| x * x + 2.0 * y * y - x * y);
        let point = patch.principal_at(0.5, 0.5, 1e-12).unwrap();
        let (fx, fy, fxx, fxy, fyy) = (2.0 * 0.5 - 0.5, 4.0 * 0.5 - 0.5, 2.0, -1.0, 4.0);
        let w = (1.0f64 + fx * fx + fy * fy).sqrt();
        let (e, f, g) = (1.0 + fx * fx, fx * fy, 1.0 + fy * fy);
        let (l, m, n) = (fxx / w, fxy / w, fyy / w);
        let gauss = (l * n - m * m) / (e * g - f * f);
        let mean = (e * n - 2.0 * f * m + g * l) / (2.0 * (e * g - f * f));
        let root = (mean * mean - gauss).sqrt();
        let (k1, k2) = (mean + root, mean - root);
        let p = point.principal;
        assert!(
            (p.lambda_u - k1).abs() < 1e-10 && (p.lambda_v - k2).abs() < 1e-10,
            "{p:?} vs {k1} {k2}"
        );
        assert!((point.position - DVec3::new(0.5, 0.5, 0.25 + 0.5 - 0.25)).length() < 1e-12);
    }

    #[test]
    fn collapsed_edge_is_evaluated_just_inside() {
        let mut patch = height_patch(|x, y| x * y);
        for c in 0..4 {
            patch.control[c] = [0.0, 0.0, 0.0];
        }
        let point = patch.principal_at(0.0, 0.3, 1e-12).unwrap();
        assert!(point.uv[0] > 0.0 && point.uv[0] < 1e-2);
        assert!(point.normal.is_finite() && point.principal.lambda_u.is_finite());
    }
}
