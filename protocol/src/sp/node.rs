use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// One node of the statistical point hierarchy in floating point: three independent Gaussians
/// (position, normal on the sphere, colour). This is both what the builder computes (the "float
/// reference") and what a decoder produces, so codec error is measured between two `SpNode`s.
///
/// Positions are in model-local coordinates (the model's offset already removed, see
/// [`crate::QuantParams`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpNode {
    /// μ_p, model-local.
    pub mu_p: Vec3,
    /// f_p¹, f_p², f_p³: orthonormal, right-handed, ordered so `sigma_p` is descending.
    pub frame_p: [Vec3; 3],
    /// σ_p¹ ≥ σ_p² ≥ σ_p³ > 0 (after the β shrink and the zero-variance floor).
    pub sigma_p: Vec3,
    /// f_n: f_n³ is the mean normal (north pole of the tangent-plane log map); f_n¹, f_n² are
    /// the axes of the normal ellipse in that tangent plane. Orthonormal, right-handed.
    pub frame_n: [Vec3; 3],
    /// σ_n¹ ≥ σ_n² > 0, in radians on the tangent plane.
    pub sigma_n: Vec2,
    /// Colour Gaussian, when the model has colour.
    pub color: Option<SpColor>,
}

/// The colour Gaussian of a node, in RGB with components in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpColor {
    pub mu_c: Vec3,
    /// Orthonormal, right-handed, ordered so `sigma_c` is descending.
    pub frame_c: [Vec3; 3],
    pub sigma_c: Vec3,
}
