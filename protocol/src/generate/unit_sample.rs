//! Unit-scale Gaussian samples (thesis §3.2.2): the part of point generation that does not
//! depend on the node. One [`UnitSample`] comes from 8 uniforms u₀…u₇ in [0, 1):
//!
//! * position from u₀, u₁, u₂ (Sobol dimensions 1–3): `r₀ = 1 − u₀ ∈ (0, 1]`,
//!   `τ = √(−2 ln r₀)`, `r₂ = 2u₂ − 1`, `ρ = √max(0, 1 − r₂²)`, `a = 2π u₁`, and
//!   `g = k·τ·(ρ cos a, ρ sin a, r₂)` with `k = √(3/2)` ([`RADIAL_STD_CORRECTION`]).
//! * normal from u₃, u₄ (dimensions 4–5): `τₙ = √(−2 ln(1 − u₃))`, `b = 2π u₄`,
//!   `(τₙ cos b, τₙ sin b)` — the ordinary 2-D Box–Muller pair, exactly N(0, 1) per axis.
//! * colour from u₅, u₆, u₇ (dimensions 6–8) with the position formula.
//!
//! Colour and normals use their own Sobol dimensions, so they are not functions of the
//! position sample (which reusing dimensions 1–3 would make them, e.g. far points would always
//! get the extreme colours).
//!
//! **Why k = √(3/2).** The thesis' 3-D form multiplies a uniform direction on the sphere by a
//! Rayleigh radius τ: E[τ²] = 2 and E[dᵢ²] = 1/3, so each axis has variance 2/3, not 1
//! (measured by the test `thesis_form_has_two_thirds_variance`). We read the thesis as
//! intending unit variance ("behave as a Gaussian distribution of unit variance") and scale by
//! √(3/2), so the generated points have the node's covariance exactly. The radial profile
//! stays the thesis' (the marginals are not exactly Gaussian).
//!
//! Reference arithmetic: the table is evaluated in f64 and rounded to f32 once; a GPU port
//! should upload [`quasi_unit_samples`] rather than re-derive it with f32 `log`/`cos` (WGSL
//! only promises ~2⁻¹¹ absolute error for `cos`).

use std::f64::consts::TAU;
use std::sync::OnceLock;

use crate::sobol::{SobolSequence, unit_f32};

/// Scale that turns the thesis' 3-D radial form into unit variance per axis.
pub const RADIAL_STD_CORRECTION: f64 = 1.224_744_871_391_589;

/// Sobol index of point 0. Index 0 gives u = 0 in every dimension, so r₀ = 1 − u₀ = 1, τ = 0
/// and the first point of every node lies exactly at its means (position, normal, colour).
/// That matters because most nodes of a converged view-dependent cut are drawn with one point
/// (Table 3.1, α = 1 1 1): starting at index 1 would put that point ≈ 1.44 σ_p¹ off the mean.
pub const FIRST_SOBOL_INDEX: u32 = 0;

/// Points per node covered by the shared quasi-random table; later points are computed on
/// the fly with the same arithmetic.
pub const QUASI_TABLE_LEN: usize = 1024;

/// Uniforms per sample.
pub const UNIFORMS_PER_SAMPLE: usize = 8;

/// Unit Gaussian samples for one point, before a node's σ, frames and means are applied.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct UnitSample {
    /// Along f_p¹, f_p², f_p³, in units of σ_p.
    pub position: [f32; 3],
    /// Along f_n¹, f_n² on the tangent plane, in units of σ_n.
    pub normal: [f32; 2],
    /// Along f_c¹, f_c², f_c³, in units of σ_c.
    pub color: [f32; 3],
}

impl UnitSample {
    /// position, normal, colour: the layout of one entry of an uploaded table.
    pub fn to_array(self) -> [f32; 8] {
        let [a, b, c] = self.position;
        let [d, e] = self.normal;
        let [f, g, h] = self.color;
        [a, b, c, d, e, f, g, h]
    }
}

/// The Rayleigh radius τ = √(−2 ln(1 − u)) of a uniform u ∈ [0, 1).
fn rayleigh(u: f64) -> f64 {
    // 1 − u ≥ 2⁻²⁴ for the f32 uniforms used here; the floor guards any other caller.
    (-2.0 * (1.0 - u).max(f64::MIN_POSITIVE).ln()).sqrt()
}

/// The thesis' 3-D form with the √(3/2) correction, from three uniforms.
pub fn radial_3d(u: [f32; 3]) -> [f32; 3] {
    let [u0, u1, u2] = u.map(f64::from);
    let tau = RADIAL_STD_CORRECTION * rayleigh(u0);
    let z = 2.0 * u2 - 1.0;
    let rho = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (TAU * u1).sin_cos();
    [
        (tau * rho * c) as f32,
        (tau * rho * s) as f32,
        (tau * z) as f32,
    ]
}

/// 2-D Box–Muller from two uniforms.
pub fn box_muller_2d(u: [f32; 2]) -> [f32; 2] {
    let tau = rayleigh(f64::from(u[0]));
    let (s, c) = (TAU * f64::from(u[1])).sin_cos();
    [(tau * c) as f32, (tau * s) as f32]
}

/// A sample from 8 uniforms u₀…u₇ (module doc).
pub fn unit_sample_from_uniforms(u: [f32; UNIFORMS_PER_SAMPLE]) -> UnitSample {
    UnitSample {
        position: radial_3d([u[0], u[1], u[2]]),
        normal: box_muller_2d([u[3], u[4]]),
        color: radial_3d([u[5], u[6], u[7]]),
    }
}

/// Quasi-random samples of points `first_point .. first_point + count` (point i uses Sobol
/// index `FIRST_SOBOL_INDEX + i`); the same for every node.
pub fn quasi_unit_samples(first_point: u32, count: usize) -> Vec<UnitSample> {
    let mut seq = SobolSequence::<UNIFORMS_PER_SAMPLE>::starting_at(
        FIRST_SOBOL_INDEX.wrapping_add(first_point),
    );
    (0..count)
        .map(|_| unit_sample_from_uniforms(seq.next_point().map(unit_f32)))
        .collect()
}

/// The first [`QUASI_TABLE_LEN`] quasi samples, computed once per process.
pub fn quasi_table() -> &'static [UnitSample] {
    static TABLE: OnceLock<Vec<UnitSample>> = OnceLock::new();
    TABLE.get_or_init(|| quasi_unit_samples(0, QUASI_TABLE_LEN))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moments(samples: impl Iterator<Item = f64>) -> (f64, f64) {
        let v: Vec<f64> = samples.collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        (
            mean,
            v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n,
        )
    }

    #[test]
    fn thesis_form_has_two_thirds_variance() {
        let samples = quasi_unit_samples(0, 1 << 14);
        for axis in 0..3 {
            let raw = samples
                .iter()
                .map(|s| f64::from(s.position[axis]) / RADIAL_STD_CORRECTION);
            let (mean, var) = moments(raw);
            assert!(mean.abs() < 0.01, "axis {axis} mean {mean}");
            assert!((var - 2.0 / 3.0).abs() < 0.01, "axis {axis} variance {var}");
        }
    }

    #[test]
    fn corrected_samples_have_unit_variance_and_no_cross_correlation() {
        let samples = quasi_unit_samples(0, 1 << 14);
        let all: Vec<[f32; 8]> = samples.iter().map(|s| s.to_array()).collect();
        for i in 0..8 {
            let (mean, var) = moments(all.iter().map(|a| f64::from(a[i])));
            assert!(
                mean.abs() < 0.01 && (var - 1.0).abs() < 0.02,
                "component {i}: {mean} {var}"
            );
            for j in 0..i {
                let cov = all
                    .iter()
                    .map(|a| f64::from(a[i]) * f64::from(a[j]))
                    .sum::<f64>()
                    / all.len() as f64;
                assert!(cov.abs() < 0.02, "components {i},{j} covariance {cov}");
            }
        }
    }

    #[test]
    fn first_sample_and_table_agree_with_direct_evaluation() {
        // Point 0 is Sobol index 0 (u = 0 everywhere): τ = 0, so it sits at the means.
        let first = quasi_table()[0];
        assert_eq!(first.to_array(), [0.0; 8]);
        // Point 1 is Sobol index 1, u = ½ everywhere: τ = √(2 ln 2), direction (−1, 0, 0).
        let second = quasi_table()[1];
        let tau = (2.0 * 2f64.ln()).sqrt();
        assert!((f64::from(second.position[0]) + RADIAL_STD_CORRECTION * tau).abs() < 1e-6);
        assert!(second.position[1].abs() < 1e-6 && second.position[2] == 0.0);
        assert_eq!(quasi_table()[700], quasi_unit_samples(700, 1)[0]);
        assert!(
            quasi_table()
                .iter()
                .all(|s| s.to_array().iter().all(|x| x.is_finite()))
        );
    }
}
