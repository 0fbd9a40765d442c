//! Point generation from a statistical point node (thesis §3.2.2–3.2.3): the CPU reference that
//! the GPU shader mirrors.
//!
//! Point i of a node, from its [`UnitSample`] `g` (see [`unit_sample`]; in `Quasi` mode the
//! Sobol point of index `i + FIRST_SOBOL_INDEX` = `i`, shared by all nodes):
//!
//! 1. position `= μ_p + (σ_p¹ g.p₀) f_p¹ + (σ_p² g.p₁) f_p² + (σ_p³ g.p₂) f_p³`
//! 2. normal: `α = σ_n¹ g.n₀`, `β = σ_n² g.n₁`, then [`exp_map::wrap_normal`]:
//!    `θ = √(α² + β²)`, `(c, s) = cos_sinc(θ)`, `n = c f_n³ + (s α) f_n¹ + (s β) f_n²`
//! 3. colour `= clamp(μ_c + Σᵢ (σ_cⁱ g.cᵢ) f_cⁱ, 0, 1)`, or [`NO_COLOR_GREY`] without colour.
//!
//! A port that uploads [`unit_sample::quasi_unit_samples`] and evaluates these steps in f32 in
//! this order (the `cos_sinc` polynomials included) matches this code to about 10⁻⁶ relative.
//!
//! `Pseudo { seed }` draws the 8 uniforms of each point from a [`Pcg32`] whose stream is the
//! bit pattern of μ_p, so different nodes get unrelated points from one seed; callers that want
//! a different pattern per frame or per node id mix that into `seed` (e.g. with
//! [`crate::prng::splitmix64`]).

pub mod exp_map;
pub mod unified;
pub mod unit_sample;

use glam::Vec3;

use crate::prng::Pcg32;
use crate::sobol::{SobolSequence, unit_f32};
use crate::sp::SpNode;
pub use unit_sample::{FIRST_SOBOL_INDEX, UnitSample};
use unit_sample::{QUASI_TABLE_LEN, UNIFORMS_PER_SAMPLE, quasi_table, unit_sample_from_uniforms};

/// Colour of points of a node without colour.
pub const NO_COLOR_GREY: f32 = 0.7;

/// Which uniform numbers feed the Gaussian transforms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleMode {
    /// Sobol sequence: the same points every frame (no temporal aliasing).
    Quasi,
    /// A seeded PRNG, for comparison.
    Pseudo { seed: u64 },
}

/// A point generated from a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratedPoint {
    pub position: Vec3,
    pub normal: Vec3,
    /// RGB in [0, 1]; a neutral grey when the node has no colour.
    pub color: Vec3,
}

/// A node's constants for generation: frame axes pre-scaled by σ, so each point costs a few
/// multiply-adds and one `cos_sinc`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeSampler {
    mu_p: Vec3,
    /// σ_pⁱ f_pⁱ.
    axes_p: [Vec3; 3],
    frame_n: [Vec3; 3],
    sigma_n: [f32; 2],
    /// μ_c and σ_cⁱ f_cⁱ.
    color: Option<(Vec3, [Vec3; 3])>,
}

impl NodeSampler {
    pub fn new(node: &SpNode) -> Self {
        let scale = |frame: &[Vec3; 3], sigma: Vec3| {
            [frame[0] * sigma.x, frame[1] * sigma.y, frame[2] * sigma.z]
        };
        Self {
            mu_p: node.mu_p,
            axes_p: scale(&node.frame_p, node.sigma_p),
            frame_n: node.frame_n,
            sigma_n: node.sigma_n.to_array(),
            color: node.color.map(|c| (c.mu_c, scale(&c.frame_c, c.sigma_c))),
        }
    }

    /// The point of unit sample `g` (module doc, steps 1–3).
    #[inline]
    pub fn point(&self, g: &UnitSample) -> GeneratedPoint {
        let [a0, a1, a2] = self.axes_p;
        let [p0, p1, p2] = g.position;
        let position = self.mu_p + a0 * p0 + a1 * p1 + a2 * p2;
        let alpha = self.sigma_n[0] * g.normal[0];
        let beta = self.sigma_n[1] * g.normal[1];
        let normal = exp_map::wrap_normal(&self.frame_n, alpha, beta);
        let color = match &self.color {
            Some((mu, [c0, c1, c2])) => {
                let [q0, q1, q2] = g.color;
                (*mu + *c0 * q0 + *c1 * q1 + *c2 * q2).clamp(Vec3::ZERO, Vec3::ONE)
            }
            None => Vec3::splat(NO_COLOR_GREY),
        };
        GeneratedPoint {
            position,
            normal,
            color,
        }
    }
}

/// Appends `count` points generated from `node` (§3.2.2) to `out`.
pub fn generate_points(node: &SpNode, count: u32, mode: SampleMode, out: &mut Vec<GeneratedPoint>) {
    let sampler = NodeSampler::new(node);
    generate_with(node, count, mode, out, |g| sampler.point(g));
}

/// [`generate_points`] for a unified node: the same unit samples, with its normal and colour
/// conditioned on its position (`unified`).
pub fn generate_unified_points(
    node: &SpNode,
    coeffs: &unified::UnifiedCoeffs,
    count: u32,
    mode: SampleMode,
    out: &mut Vec<GeneratedPoint>,
) {
    let sampler = unified::UnifiedSampler::new(node, coeffs);
    generate_with(node, count, mode, out, |g| sampler.point(g));
}

/// The unit samples of `mode` for `count` points of `node`, each turned into a point by `point`.
fn generate_with(
    node: &SpNode,
    count: u32,
    mode: SampleMode,
    out: &mut Vec<GeneratedPoint>,
    point: impl Fn(&UnitSample) -> GeneratedPoint,
) {
    let count = count as usize;
    out.reserve(count);
    match mode {
        SampleMode::Quasi => {
            let table = quasi_table();
            let from_table = count.min(table.len());
            out.extend(table[..from_table].iter().map(&point));
            if count > from_table {
                let first = FIRST_SOBOL_INDEX.wrapping_add(QUASI_TABLE_LEN as u32);
                let mut seq = SobolSequence::<UNIFORMS_PER_SAMPLE>::starting_at(first);
                out.extend(
                    (from_table..count)
                        .map(|_| point(&unit_sample_from_uniforms(seq.next_point().map(unit_f32)))),
                );
            }
        }
        SampleMode::Pseudo { seed } => {
            let mut rng = Pcg32::new(seed, pseudo_stream(node));
            out.extend((0..count).map(|_| {
                let u: [f32; UNIFORMS_PER_SAMPLE] = std::array::from_fn(|_| rng.next_unit_f32());
                point(&unit_sample_from_uniforms(u))
            }));
        }
    }
}

/// The PRNG stream of a node: its μ_p bits.
fn pseudo_stream(node: &SpNode) -> u64 {
    let [x, y, z] = node.mu_p.to_array().map(f32::to_bits);
    (u64::from(x) << 32 | u64::from(y)) ^ u64::from(z).rotate_left(16)
}
