//! The exponential map that wraps a tangent-plane normal sample back onto the unit sphere
//! (thesis §3.2.2, the inverse of the §2.3 log map), with its trigonometry as polynomials a
//! shader can repeat term by term.
//!
//! A tangent-plane sample (α, β) around the frame f_n — α along f_n¹, β along f_n², f_n³ the
//! pole — has θ = √(α² + β²) (the geodesic angle from the pole) and φ = atan2(β, α). The
//! normal is `cos θ f_n³ + sin θ (cos φ f_n¹ + sin φ f_n²)`
//! `= cos θ f_n³ + (sin θ / θ)(α f_n¹ + β f_n²)`, which needs neither φ nor atan2.
//!
//! For θ ≤ π both factors are Taylor polynomials in t = θ² through t⁸ (truncation error
//! < 1.5·10⁻⁷ for cos, < 10⁻⁸ for sin θ/θ). A larger θ (only for σ_n of a radian or more) is
//! reduced exactly: θ modulo 2π, then θ′ = 2π − θ with a negated sine past π.

use std::f32::consts::{PI, TAU};

/// `(−1)^k / (2k)!`, k = 0..=8.
pub const COS_COEFFS: [f32; 9] = [
    1.0,
    -0.5,
    0.041_666_668,
    -0.001_388_888_9,
    2.480_158_7e-5,
    -2.755_732e-7,
    2.087_675_7e-9,
    -1.147_074_6e-11,
    4.779_477_3e-14,
];

/// `(−1)^k / (2k+1)!`, k = 0..=8.
pub const SINC_COEFFS: [f32; 9] = [
    1.0,
    -0.166_666_67,
    0.008_333_334,
    -0.000_198_412_7,
    2.755_732e-6,
    -2.505_210_8e-8,
    1.605_904_4e-10,
    -7.647_164e-13,
    2.811_457_3e-15,
];

/// Horner evaluation of `Σ c_k t^k`, highest term first (the order a port must keep). Plain
/// multiply-add: `mul_add` would be a slow libm call on CPUs built without FMA.
#[inline]
fn horner(coeffs: &[f32; 9], t: f32) -> f32 {
    coeffs.iter().rev().fold(0.0, |acc, &c| acc * t + c)
}

/// `(cos θ, sin θ / θ)` (1 for the second at θ = 0). Both are even, so a negative θ gives the
/// values at |θ|; NaN and infinity give (1, 0).
#[inline]
pub fn cos_sinc(theta: f32) -> (f32, f32) {
    if theta <= PI {
        let t = theta * theta;
        return (horner(&COS_COEFFS, t), horner(&SINC_COEFFS, t));
    }
    if !theta.is_finite() {
        return (1.0, 0.0);
    }
    // Exact periodic reduction: cos is even about π, sin odd.
    let reduced = theta.rem_euclid(TAU);
    let (folded, sign) = if reduced > PI {
        (TAU - reduced, -1.0)
    } else {
        (reduced, 1.0)
    };
    let t = folded * folded;
    (
        horner(&COS_COEFFS, t),
        sign * folded * horner(&SINC_COEFFS, t) / theta,
    )
}

/// The unit normal of tangent-plane sample `(alpha, beta)` (radians) around
/// `frame_n = [f¹, f², f³]`.
#[inline]
pub fn wrap_normal(frame_n: &[glam::Vec3; 3], alpha: f32, beta: f32) -> glam::Vec3 {
    let theta = (alpha * alpha + beta * beta).sqrt();
    let (c, sinc) = cos_sinc(theta);
    c * frame_n[2] + (sinc * alpha) * frame_n[0] + (sinc * beta) * frame_n[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_std_trig_over_several_turns() {
        for i in 0..=4000 {
            let theta = i as f32 * 0.005;
            let (c, s) = cos_sinc(theta);
            let want_s = if theta == 0.0 {
                1.0
            } else {
                f64::from(theta).sin() / f64::from(theta)
            };
            assert!(
                (f64::from(c) - f64::from(theta).cos()).abs() < 2e-6,
                "cos {theta}: {c}"
            );
            assert!((f64::from(s) - want_s).abs() < 2e-6, "sinc {theta}: {s}");
        }
        assert_eq!(cos_sinc(f32::NAN), (1.0, 0.0));
    }

    #[test]
    fn wrapped_normals_are_unit_and_at_angle_theta() {
        let frame = [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z];
        for (a, b) in [(0.0, 0.0), (0.3, -0.2), (-2.0, 1.0), (4.0, 3.0)] {
            let n = wrap_normal(&frame, a, b);
            let theta = (a * a + b * b).sqrt();
            assert!((n.length() - 1.0).abs() < 2e-6);
            assert!((n.z - theta.cos()).abs() < 2e-6, "({a}, {b}) -> {n}");
            if theta > 0.0 && theta < PI {
                // The tangential direction is (α, β) itself.
                let phi = b.atan2(a);
                assert!((n.y.atan2(n.x) - phi).abs() < 1e-5);
            }
        }
    }
}
