//! Unified-attribute generation (thesis §2.3.1, §3.2.5): a node whose normals and colours are
//! correlated with where its points lie, as an 8-D Gaussian over (position, log-map normal,
//! colour) keeps them and three separate Gaussians do not.
//!
//! The 8-D Gaussian is kept in its block-Cholesky form rather than its 8-D eigenframe: the
//! position Gaussian as today, then normal and colour *given the position*. In the unit
//! coordinates of each block's own frame (z: position along f_pⁱ over σ_pⁱ; w: the log-map
//! normal along f_n¹, f_n² over σ_nⁱ; q: colour along f_cⁱ over σ_cⁱ),
//!
//! `w = K_n z + L_n ε_n`, `q = K_c z + L_c ε_c`, with `L Lᵀ = I − K Kᵀ`,
//!
//! where K holds the correlations between a block and the position (its largest singular
//! value below 1) and ε are the unit samples the separate generator already draws. This is
//! the same Gaussian as the 8-D one (position–normal and position–colour blocks; colour is
//! conditioned on position only, not also on the normal — an approximation), the marginal σ of
//! every block stays the node's own (so culling bounds are unchanged), and a unified point
//! costs the separate point plus 15 multiply-adds, not an 8-D rotation.

use super::{GeneratedPoint, NodeSampler, UnitSample};
use crate::sp::SpNode;

/// Largest singular value a correlation block may keep: a block with K Kᵀ = I would have no
/// conditional spread left, and quantized correlations must not cross it.
pub const MAX_CORRELATION: f32 = 0.98;

/// The correlations of one node's normal and colour with its position.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UnifiedCoeffs {
    /// Row i: the correlation of wⁱ (the log-map normal along f_nⁱ, unit σ) with z¹ z² z³.
    pub normal: [[f32; 3]; 2],
    /// Row i: the correlation of qⁱ (colour along f_cⁱ) with z¹ z² z³; zero without colour.
    pub color: [[f32; 3]; 3],
}

impl UnifiedCoeffs {
    /// No correlation: the separate node.
    pub const SEPARATE: UnifiedCoeffs = UnifiedCoeffs {
        normal: [[0.0; 3]; 2],
        color: [[0.0; 3]; 3],
    };
}

/// Lower-triangular factor of `I − K Kᵀ` for an R×3 block, shrinking K until that is positive
/// definite with margin (sample estimates and quantization can leave it just outside).
fn conditional_factor<const R: usize>(k: &mut [[f32; 3]; R]) -> [[f32; R]; R] {
    for _ in 0..64 {
        if let Some(l) = cholesky_of_residual(k) {
            return l;
        }
        for row in k.iter_mut() {
            for v in row.iter_mut() {
                *v *= 0.9;
            }
        }
    }
    *k = [[0.0; 3]; R];
    let mut identity = [[0.0; R]; R];
    for (i, row) in identity.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    identity
}

fn cholesky_of_residual<const R: usize>(k: &[[f32; 3]; R]) -> Option<[[f32; R]; R]> {
    let floor = 1.0 - MAX_CORRELATION * MAX_CORRELATION;
    let mut m = [[0f64; R]; R];
    for i in 0..R {
        for j in 0..R {
            let dot: f64 = (0..3)
                .map(|t| f64::from(k[i][t]) * f64::from(k[j][t]))
                .sum();
            m[i][j] = if i == j { 1.0 } else { 0.0 } - dot;
        }
    }
    let mut l = [[0f64; R]; R];
    for i in 0..R {
        for j in 0..=i {
            let s: f64 = (0..j).map(|t| l[i][t] * l[j][t]).sum();
            if i == j {
                let d = m[i][i] - s;
                if !d.is_finite() || d < f64::from(floor) {
                    return None;
                }
                l[i][i] = d.sqrt();
            } else {
                l[i][j] = (m[i][j] - s) / l[j][j];
            }
        }
    }
    Some(l.map(|row| row.map(|v| v as f32)))
}

/// A node's constants for unified generation: the separate sampler and the conditional blocks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnifiedSampler {
    base: NodeSampler,
    k_n: [[f32; 3]; 2],
    l_n: [[f32; 2]; 2],
    k_c: [[f32; 3]; 3],
    l_c: [[f32; 3]; 3],
}

impl UnifiedSampler {
    /// `coeffs` are shrunk where needed so both conditional covariances stay positive definite.
    pub fn new(node: &SpNode, coeffs: &UnifiedCoeffs) -> Self {
        let mut k_n = coeffs.normal;
        let mut k_c = if node.color.is_some() {
            coeffs.color
        } else {
            [[0.0; 3]; 3]
        };
        let l_n = conditional_factor(&mut k_n);
        let l_c = conditional_factor(&mut k_c);
        Self {
            base: NodeSampler::new(node),
            k_n,
            l_n,
            k_c,
            l_c,
        }
    }

    /// The correlations in use (after any shrinking).
    pub fn coeffs(&self) -> UnifiedCoeffs {
        UnifiedCoeffs {
            normal: self.k_n,
            color: self.k_c,
        }
    }

    /// The point of unit sample `g`: its normal and colour samples moved to their conditional
    /// Gaussians given its position sample, then the separate steps.
    #[inline]
    pub fn point(&self, g: &UnitSample) -> GeneratedPoint {
        let z = g.position;
        let dot = |k: &[f32; 3]| k[0] * z[0] + k[1] * z[1] + k[2] * z[2];
        let e = g.normal;
        let normal = [
            dot(&self.k_n[0]) + self.l_n[0][0] * e[0],
            dot(&self.k_n[1]) + self.l_n[1][0] * e[0] + self.l_n[1][1] * e[1],
        ];
        let c = g.color;
        let l = &self.l_c;
        let color = [
            dot(&self.k_c[0]) + l[0][0] * c[0],
            dot(&self.k_c[1]) + l[1][0] * c[0] + l[1][1] * c[1],
            dot(&self.k_c[2]) + l[2][0] * c[0] + l[2][1] * c[1] + l[2][2] * c[2],
        ];
        self.base.point(&UnitSample {
            position: z,
            normal,
            color,
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::{Vec2, Vec3};

    use super::*;
    use crate::generate::unit_sample::quasi_table;
    use crate::sp::SpColor;

    fn node() -> SpNode {
        SpNode {
            mu_p: Vec3::ZERO,
            frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_p: Vec3::new(2.0, 1.0, 0.1),
            frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_n: Vec2::new(0.3, 0.2),
            color: Some(SpColor {
                mu_c: Vec3::splat(0.5),
                frame_c: [Vec3::X, Vec3::Y, Vec3::Z],
                sigma_c: Vec3::new(0.1, 0.05, 0.02),
            }),
        }
    }

    /// Sample correlation of a and b over the table.
    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - ma) * (y - mb))
            .sum::<f64>()
            / n;
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum::<f64>() / n;
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum::<f64>() / n;
        cov / (va * vb).sqrt()
    }

    #[test]
    fn generated_points_carry_the_correlations_and_keep_the_marginals() {
        let coeffs = UnifiedCoeffs {
            normal: [[0.8, 0.0, 0.0], [0.0, -0.5, 0.0]],
            color: [[0.0, 0.7, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 0.0]],
        };
        let node = node();
        let sampler = UnifiedSampler::new(&node, &coeffs);
        assert_eq!(
            sampler.coeffs(),
            coeffs,
            "valid coefficients are kept as they are"
        );
        let points: Vec<GeneratedPoint> = quasi_table().iter().map(|g| sampler.point(g)).collect();
        let x: Vec<f64> = points.iter().map(|p| f64::from(p.position.x)).collect();
        let y: Vec<f64> = points.iter().map(|p| f64::from(p.position.y)).collect();
        // Small σ_n: the normal's x and y components are the log-map coordinates to first order.
        let nx: Vec<f64> = points.iter().map(|p| f64::from(p.normal.x)).collect();
        let ny: Vec<f64> = points.iter().map(|p| f64::from(p.normal.y)).collect();
        let r: Vec<f64> = points.iter().map(|p| f64::from(p.color.x)).collect();
        let g: Vec<f64> = points.iter().map(|p| f64::from(p.color.y)).collect();
        assert!(
            (correlation(&nx, &x) - 0.8).abs() < 0.05,
            "{}",
            correlation(&nx, &x)
        );
        assert!((correlation(&ny, &y) + 0.5).abs() < 0.05);
        assert!(correlation(&nx, &y).abs() < 0.05);
        assert!((correlation(&r, &y) - 0.7).abs() < 0.05);
        assert!((correlation(&g, &x) - 0.3).abs() < 0.05);
        // The marginal spread of the normal is still σ_n (first order in the angle).
        let n = nx.len() as f64;
        let sd = (nx.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        assert!((sd - 0.3).abs() < 0.03, "{sd}");
    }

    #[test]
    fn separate_coefficients_give_the_separate_points() {
        let node = node();
        let unified = UnifiedSampler::new(&node, &UnifiedCoeffs::SEPARATE);
        let separate = NodeSampler::new(&node);
        for g in quasi_table().iter().take(64) {
            assert_eq!(unified.point(g), separate.point(g));
        }
    }

    #[test]
    fn impossible_correlations_are_shrunk_until_the_blocks_are_valid() {
        let coeffs = UnifiedCoeffs {
            normal: [[1.5, 0.0, 0.0], [0.9, 0.9, 0.0]],
            color: [[f32::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]],
        };
        let s = UnifiedSampler::new(&node(), &coeffs);
        let k = s.coeffs();
        for row in k.normal.iter().chain(&k.color) {
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!(norm <= MAX_CORRELATION + 1e-6, "{k:?}");
        }
        assert_eq!(
            k.color, [[0.0; 3]; 3],
            "a NaN block falls back to no correlation"
        );
        let p = s.point(&quasi_table()[5]);
        assert!(p.normal.is_finite() && p.color.is_finite());
    }
}
