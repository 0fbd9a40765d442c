//! The float differential point (the builder's reference and the decoder's output), the
//! rectangle extents the ε/δ tolerances give (§2.2) and the per-pixel normal of eq. 5.3 that a
//! renderer evaluates on the rectangle.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// One differential point p (thesis §2.2): position x_p, principal frame (û_p, v̂_p, n̂_p),
/// signed principal curvatures and the rectangle r_p on the tangent plane τ_p.
///
/// Sign convention (do Carmo, as the thesis): `dN_p(û) = −λ_u û`, so λ > 0 where the surface
/// bends towards n̂ (its centre of curvature is at `x_p + n̂/λ`) and λ < 0 where it bends away.
/// On a sphere with outward normals both curvatures are −1/R. The sign is what distinguishes a
/// bump from a dent and a saddle (ρ < 0) from an ellipsoid (ρ > 0); the codec keeps it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DpNode {
    /// x_p, model-local (offset removed, see [`crate::QuantParams`]).
    pub position: Vec3,
    /// û_p: unit direction of the curvature of larger magnitude.
    pub dir_u: Vec3,
    /// v̂_p: unit, orthogonal to û_p; the normal is `n̂_p = û_p × v̂_p`.
    pub dir_v: Vec3,
    /// λ_u (1 / model units), |λ_u| ≥ |λ_v|.
    pub lambda_u: f32,
    /// λ_v (1 / model units).
    pub lambda_v: f32,
    /// Half extents of r_p along û_p and v̂_p (model units): r_p = [−a, a] × [−b, b].
    pub half_extent: [f32; 2],
}

impl DpNode {
    /// n̂_p = û_p × v̂_p.
    pub fn normal(&self) -> Vec3 {
        self.dir_u.cross(self.dir_v)
    }

    /// ρ_p = λ_v / λ_u ∈ [−1, 1]; 0 for a flat point.
    pub fn rho(&self) -> f32 {
        rho_of(self.lambda_u, self.lambda_v)
    }

    /// Unit normal at tangent-plane coordinates (u, v) of r_p, in model space (eq. 5.3 mapped
    /// through the frame).
    pub fn normal_at(&self, u: f32, v: f32) -> Vec3 {
        let local = tangent_normal(self.lambda_u, self.rho(), u, v);
        (self.dir_u * local.x + self.dir_v * local.y + self.normal() * local.z).normalize_or_zero()
    }

    /// Model-space point of τ_p at tangent-plane coordinates (u, v).
    pub fn tangent_point(&self, u: f32, v: f32) -> Vec3 {
        self.position + self.dir_u * u + self.dir_v * v
    }

    /// Reach of the surface patch this DP stands for: the radius of a sphere around
    /// `position` holding r_p lifted onto its quadric (half diagonal plus the sagitta
    /// ½|λ_u|r², capped at r), and the largest angle (radians) its normals turn away from n̂
    /// over r_p (atan |λ_u| r). Conservative: |λ_v| ≤ |λ_u|.
    pub fn patch_reach(&self) -> (f32, f32) {
        let [a, b] = self.half_extent;
        let r = (a * a + b * b).sqrt();
        let sagitta = (0.5 * self.lambda_u.abs() * r * r).min(r);
        (r + sagitta, (self.lambda_u.abs() * r).atan())
    }

    /// The four corners of r_p, counter-clockwise in (u, v): (+,+), (−,+), (−,−), (+,−).
    pub fn corners(&self) -> [Vec3; 4] {
        let [a, b] = self.half_extent;
        [
            self.tangent_point(a, b),
            self.tangent_point(-a, b),
            self.tangent_point(-a, -b),
            self.tangent_point(a, -b),
        ]
    }
}

/// ρ = λ_v / λ_u clamped to [−1, 1]; 0 when λ_u is 0 (then λ_v is 0 too).
pub fn rho_of(lambda_u: f32, lambda_v: f32) -> f32 {
    if lambda_u == 0.0 || !lambda_u.is_finite() {
        return 0.0;
    }
    (lambda_v / lambda_u).clamp(-1.0, 1.0)
}

/// Half extents of r_p that follow from the curvatures alone (§2.2): along each principal
/// direction `min(δ, √(2ε − ε²) / |λ|)`, and δ where λ is 0. `epsilon` is the maximum
/// principal error (0 < ε ≤ 1, dimensionless), `delta` the maximum principal width (model units).
pub fn curvature_half_extents(lambda_u: f32, lambda_v: f32, epsilon: f32, delta: f32) -> [f32; 2] {
    let reach = (2.0 * epsilon - epsilon * epsilon).max(0.0).sqrt();
    let extent = |lambda: f32| {
        let magnitude = lambda.abs();
        if magnitude * delta <= reach {
            delta
        } else {
            reach / magnitude
        }
    };
    [extent(lambda_u), extent(lambda_v)]
}

/// The per-pixel normal of a DP (thesis eq. 5.3), in the DP's local frame
/// (ê_x = û_p, ê_y = v̂_p, ê_z = n̂_p), normalized. This is the formula a fragment shader
/// evaluates at the rectangle coordinates (u, v) of each pixel:
///
/// ```text
/// ψ(u, v) = (u² + ρ v²) / √(u² + v²)
/// k(u, v) = arcsin(clamp(λ_u ψ, −1, 1)) / ψ        (k = λ_u where |ψ| is ~0, the limit)
/// n(u, v) = normalize(ê_z − k · (u ê_x + ρ v ê_y))
/// ```
///
/// For small (u, v) this is `ê_z − (λ_u u, λ_v v, 0)`: the normal tilts towards +u where
/// λ_u < 0 (convex seen from the normal side), as `dN(û) = −λ_u û` says. λ_u ψ is the normal
/// curvature times the distance, so the clamp only acts outside the ε-rectangle (rectangles
/// widened for undersampling), where the semicircle of S_p has ended; there the normal stays
/// at the semicircle's end value instead of becoming NaN.
pub fn tangent_normal(lambda_u: f32, rho: f32, u: f32, v: f32) -> Vec3 {
    let r2 = u * u + v * v;
    let slope = if r2 <= f32::MIN_POSITIVE {
        lambda_u
    } else {
        let psi = (u * u + rho * v * v) / r2.sqrt();
        let arg = lambda_u * psi;
        // Below ~1e-4 arcsin(x)/x = 1 to f32 precision; it also avoids 0/0 on the lines ψ = 0.
        if arg.abs() < 1e-4 {
            lambda_u
        } else {
            arg.clamp(-1.0, 1.0).asin() / psi
        }
    };
    Vec3::new(-slope * u, -slope * rho * v, 1.0).normalize_or_zero()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_normal_is_first_order_arc_length_expansion() {
        // Outward-normal sphere of radius 2: λ = −1/2 both ways. At the projected distance
        // u = R sin(a) the arc length is s = R a, and eq. 2.6 gives N(0) + s dN(û) = (a, 0, 1).
        let radius = 2.0f32;
        let angle = 0.3f32;
        let u = radius * angle.sin();
        let n = tangent_normal(-1.0 / radius, 1.0, u, 0.0);
        let expected = Vec3::new(angle, 0.0, 1.0).normalize();
        assert!((n - expected).length() < 1e-5, "{n:?} vs {expected:?}");
    }

    #[test]
    fn flat_point_keeps_normal() {
        assert_eq!(tangent_normal(0.0, 0.0, 0.7, -0.2), Vec3::Z);
    }

    #[test]
    fn extents_follow_epsilon_and_delta() {
        let [a, b] = curvature_half_extents(4.0, -0.001, 0.02, 0.5);
        let reach = (0.04f32 - 0.0004).sqrt();
        assert!((a - reach / 4.0).abs() < 1e-7);
        assert_eq!(b, 0.5);
        assert_eq!(curvature_half_extents(0.0, 0.0, 0.02, 0.5), [0.5, 0.5]);
    }

    #[test]
    fn saddle_normal_tilts_opposite_ways() {
        let n_u = tangent_normal(1.0, -1.0, 0.1, 0.0);
        let n_v = tangent_normal(1.0, -1.0, 0.0, 0.1);
        assert!(n_u.x < 0.0 && n_v.y > 0.0);
    }
}
