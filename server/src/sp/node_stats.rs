//! The three Gaussians of one node (thesis §2.3): PCA of positions, PCA of normals in the
//! tangent plane at the mean normal (log map), PCA of colours; plus the zero-variance rules of
//! §3.2.2 and the β curvature shrink. Everything is computed in f64 and stored as f32.

use cas_protocol::{SpColor, SpNode};
use glam::{DVec3, Vec2, Vec3};

use super::eigen::{orthonormal_to, sym_eigen2, sym_eigen3, tangent_basis};
use super::moments::Moments3;
use super::split::PointRec;

/// η0 of §2.3: the share of the PCA width β never goes below.
pub const ETA0: f64 = 0.5;
/// η1 of §2.3: sets how fast β falls with curvature.
pub const ETA1: f64 = 1.0 / 6.0;

/// σ_p floor relative to the model's bounding-box diagonal. The thesis uses ~1e-15 absolute,
/// which is below what f32 positions resolve; 1e-7·diagonal is about one f32 ulp of the
/// largest local coordinate, so anything smaller is rounding noise anyway.
pub const SIGMA_P_FLOOR_REL: f64 = 1e-7;
/// σ_n floor in radians: below the angular resolution of f32 unit normals (~1e-7) it would
/// only be noise, and it keeps the tangent-plane Gaussian non-degenerate.
pub const SIGMA_N_FLOOR_RAD: f64 = 1e-6;
/// σ_c floor in RGB units of [0, 1]: far below one 8-bit step (1/255).
pub const SIGMA_C_FLOOR: f64 = 1e-4;

/// Normals whose sum is shorter than this share of their count are taken as cancelling
/// (both sides of a thin sheet): the mean normal then comes from the position PCA.
const NORMAL_SUM_MIN_REL: f64 = 1e-3;

/// The β factor of §2.3, with σ_n¹ in radians.
///
/// As printed, β = η0 + (1−η0)·min(0, (1−η1)·√(σ_n¹/σ_p¹)) is always η0. The text beside it
/// says what it is for: β = 1 where the surface is flat, shrinking σ_p where the curvature is
/// high, never below η0 of the PCA width. We read the `min(0, …)` as `max(0, 1 − …)`:
///
///   β = η0 + (1−η0)·max(0, 1 − (1−η1)·√(κ·σ_p¹)),  κ ≈ σ_n¹/σ_p¹,
///
/// and use the dimensionless curvature κ·σ_p¹ (the curvature in units of the node's own width)
/// rather than κ itself, which has units of 1/length and would make β depend on the model's
/// units. κ·σ_p¹ = σ_n¹: the angular spread of the normals over the node, which is also what
/// sets how far a flat ellipsoid protrudes from a curved surface (the sagitta of an arc of
/// half-width w on radius R is w·(κw)/2, i.e. proportional to w·σ_n¹). So β = 1 at σ_n¹ = 0,
/// β ≈ 0.87 at σ_n¹ = 0.1 rad, and β = η0 once σ_n¹ ≥ 1/(1−η1)² = 1.44 rad (the coarse nodes
/// the η0 clause is there for). The square root is the thesis's.
pub fn beta(sigma_n1_rad: f64) -> f64 {
    let shrink = (1.0 - (1.0 - ETA1) * sigma_n1_rad.max(0.0).sqrt()).max(0.0);
    ETA0 + (1.0 - ETA0) * shrink
}

/// Inputs shared by every node of one build.
#[derive(Clone, Copy, Debug)]
pub struct StatsContext<'a> {
    /// Unit normals indexed by input point; empty when the cloud has none.
    pub normals: &'a [[f32; 3]],
    /// 8-bit colours indexed by input point, when colour statistics are wanted.
    pub colors: Option<&'a [[u8; 3]]>,
    /// Absolute σ_p floor (model-local units).
    pub sigma_p_floor: f64,
    pub beta: bool,
}

/// The Gaussians of the points `recs` (never empty: the builder makes no empty nodes; an empty
/// slice gives a unit-free node at the origin rather than a panic).
pub fn node_stats(recs: &[PointRec], ctx: &StatsContext) -> SpNode {
    let mut first = FirstPass::default();
    for r in recs {
        first.add(
            r.pos,
            unit_normal(ctx.normals, r.index),
            ctx.colors
                .and_then(|colors| colors.get(r.index as usize))
                .copied(),
        );
    }
    let mut normals = first.normal_pass();
    for n in recs
        .iter()
        .filter_map(|r| unit_normal(ctx.normals, r.index))
    {
        normals.add(n);
    }
    first.finish(&normals, ctx.colors.is_some(), ctx.sigma_p_floor, ctx.beta)
}

/// The first sweep over a node's points, in the order given: the position moments, the
/// normal sum and the colour moments. [`node_stats`] runs it over a slice; the subtree
/// assembler (`jobs`) feeds it the points of nodes too large to hold, in the same order, so
/// both give the same bits.
#[derive(Clone, Debug, Default)]
pub struct FirstPass {
    origin: Option<DVec3>,
    positions: Moments3,
    colors: Moments3,
    normal_sum: DVec3,
    normal_count: u64,
}

impl FirstPass {
    #[inline(always)]
    pub fn add(&mut self, pos: [f32; 3], normal: Option<DVec3>, color: Option<[u8; 3]>) {
        let p = to_f64(pos);
        let origin = *self.origin.get_or_insert(p);
        self.positions.add_f64(p - origin);
        if let Some(n) = normal {
            self.normal_sum += n;
            self.normal_count += 1;
        }
        if let Some(c) = color {
            self.colors
                .add_f64(DVec3::new(c[0].into(), c[1].into(), c[2].into()) / 255.0);
        }
    }

    fn position_eigen(&self) -> super::eigen::Eigen3 {
        sym_eigen3(self.positions.covariance())
    }

    /// The mean normal: the normalized sum, or the position PCA's f³ where the normals cancel.
    fn mean_normal(&self) -> DVec3 {
        let length = self.normal_sum.length();
        if self.normal_count > 0 && length > NORMAL_SUM_MIN_REL * self.normal_count as f64 {
            self.normal_sum / length
        } else {
            self.position_eigen().vectors[2]
        }
    }

    /// The second sweep's accumulator, about this node's mean normal.
    pub fn normal_pass(&self) -> NormalPass {
        NormalPass::about(self.mean_normal())
    }

    /// The node, from both sweeps. `has_color` says whether the build keeps colour (a node
    /// then has a colour Gaussian even when none of its points had one).
    pub fn finish(
        &self,
        normals: &NormalPass,
        has_color: bool,
        sigma_p_floor: f64,
        beta_on: bool,
    ) -> SpNode {
        let origin = self.origin.unwrap_or(DVec3::ZERO);
        let mu_p = origin + self.positions.mean();
        let eigen = self.position_eigen();
        let sigma_pca = eigen.values.map(|v| v.max(0.0).sqrt());
        let normal = normals.finish();
        let frame_p = position_frame(eigen.vectors, sigma_pca, normals.mean, sigma_p_floor);
        let scale = if beta_on { beta(normal.sigma[0]) } else { 1.0 };
        let sigma_p = sigma_pca.map(|s| (s * scale).max(sigma_p_floor));
        SpNode {
            mu_p: mu_p.as_vec3(),
            frame_p: frame_p.map(|f| f.as_vec3()),
            sigma_p: Vec3::from_array(sigma_p.map(|s| s as f32)),
            frame_n: normal.frame.map(|f| f.as_vec3()),
            sigma_n: Vec2::new(normal.sigma[0] as f32, normal.sigma[1] as f32),
            color: has_color.then(|| color_gaussian(&self.colors)),
        }
    }
}

/// The normal of input point `index` as a unit f64 vector; `None` when missing, non-finite or
/// degenerate. Importers deliver unit normals, so renormalizing is rarely needed.
#[inline(always)]
pub(crate) fn unit_normal(normals: &[[f32; 3]], index: u32) -> Option<DVec3> {
    let n = to_f64(*normals.get(index as usize)?);
    let len2 = n.length_squared();
    if (len2 - 1.0).abs() < 1e-5 {
        Some(n)
    } else if len2.is_finite() && len2 > 0.25 {
        Some(n / len2.sqrt())
    } else {
        None
    }
}

/// atan(x) to ~1e-8 rad (the Cephes single-precision reduction and polynomial, evaluated in
/// f64): the log map needs one per normal per node, and libm's atan2 dominated the profile.
#[inline(always)]
fn atan_fast(x: f64) -> f64 {
    let (sign, x) = if x < 0.0 { (-1.0, -x) } else { (1.0, x) };
    let (base, x) = if x > 2.414_213_562_373_095 {
        (std::f64::consts::FRAC_PI_2, -1.0 / x)
    } else if x > 0.414_213_562_373_095 {
        (std::f64::consts::FRAC_PI_4, (x - 1.0) / (x + 1.0))
    } else {
        (0.0, x)
    };
    let z = x * x;
    let poly = ((8.053_744_495_38e-2 * z - 1.387_768_560_32e-1) * z + 1.997_771_064_78e-1) * z
        - 3.333_294_915_39e-1;
    sign * (base + poly * z * x + x)
}

/// The angle θ ∈ [0, π] with sin θ ∝ `sin` ≥ 0 and cos θ ∝ `cos`.
#[inline(always)]
fn angle_fast(sin: f64, cos: f64) -> f64 {
    if cos > 0.0 {
        atan_fast(sin / cos)
    } else if cos < 0.0 {
        std::f64::consts::PI + atan_fast(sin / cos)
    } else {
        std::f64::consts::FRAC_PI_2
    }
}

fn to_f64(p: [f32; 3]) -> DVec3 {
    DVec3::new(p[0].into(), p[1].into(), p[2].into())
}

/// f_p from the eigenvectors with the zero-variance rules of §3.2.2, f³ on the side of the
/// mean normal. One zero variance (a flat patch) needs no rule: f³ is already the plane normal.
fn position_frame(eigen: [DVec3; 3], sigma: [f64; 3], normal: DVec3, floor: f64) -> [DVec3; 3] {
    let zeros = sigma.iter().filter(|&&s| s <= floor).count();
    match zeros {
        // All points coincide: z along the normal, x/y any tangent pair.
        3 => {
            let [e1, e2] = tangent_basis(normal);
            [e1, e2, normal]
        }
        // Points on a line: keep its direction, turn z towards the normal.
        2 => {
            let f1 = eigen[0];
            let f3 = orthonormal_to(normal, f1);
            [f1, f3.cross(f1), f3]
        }
        // Flipping f³ and f² together is a half-turn about f¹: still right-handed.
        _ if eigen[2].dot(normal) < 0.0 => [eigen[0], -eigen[1], -eigen[2]],
        _ => eigen,
    }
}

struct NormalGaussian {
    /// f_n¹, f_n², f_n³ = mean.
    frame: [DVec3; 3],
    /// Radians, descending, floored.
    sigma: [f64; 2],
}

/// §2.3: the mean normal (normalized sum) is the north pole; each normal maps to the tangent
/// plane by the log map w = θ·t̂ (θ its angle to the pole, t̂ its direction in the plane). The
/// thesis writes the coordinates as (θ sin φ, θ cos φ), i.e. the same map with the azimuth φ
/// measured from the other tangent axis; the ellipse axes come out the same. The second moments
/// are taken about the pole, where the generator centres its Gaussian.
#[derive(Clone, Debug)]
pub struct NormalPass {
    mean: DVec3,
    basis: [DVec3; 2],
    suu: f64,
    suv: f64,
    svv: f64,
    count: u64,
}

impl NormalPass {
    fn about(mean: DVec3) -> Self {
        Self {
            mean,
            basis: tangent_basis(mean),
            suu: 0.0,
            suv: 0.0,
            svv: 0.0,
            count: 0,
        }
    }

    /// Adds one unit normal (see [`unit_normal`]).
    #[inline(always)]
    pub fn add(&mut self, n: DVec3) {
        let [e1, e2] = self.basis;
        let cos = n.dot(self.mean);
        let tangent = n - self.mean * cos;
        let sin = tangent.length();
        let (u, v) = if sin > 1e-300 {
            let w = tangent * (angle_fast(sin, cos) / sin);
            (w.dot(e1), w.dot(e2))
        } else {
            // On the pole, or exactly opposite it (direction undefined: put it along e1).
            (if cos < 0.0 { std::f64::consts::PI } else { 0.0 }, 0.0)
        };
        self.suu += u * u;
        self.suv += u * v;
        self.svv += v * v;
        self.count += 1;
    }

    fn finish(&self) -> NormalGaussian {
        let [e1, e2] = self.basis;
        let count = self.count.max(1) as f64;
        let (variance, axis) = sym_eigen2(self.suu / count, self.suv / count, self.svv / count);
        let f1 = (e1 * axis.x + e2 * axis.y).normalize_or(e1);
        let sigma = variance.map(|v| v.max(0.0).sqrt().max(SIGMA_N_FLOOR_RAD));
        NormalGaussian {
            frame: [f1, self.mean.cross(f1), self.mean],
            sigma,
        }
    }
}

/// PCA of the colours in RGB [0, 1]. Zero variances need no frame rule (§3.2.2): any
/// orientation of a degenerate colour spread is equally right.
fn color_gaussian(moments: &Moments3) -> SpColor {
    let eigen = sym_eigen3(moments.covariance());
    SpColor {
        mu_c: moments.mean().as_vec3(),
        frame_c: eigen.vectors.map(|f| f.as_vec3()),
        sigma_c: Vec3::from_array(
            eigen
                .values
                .map(|v| v.max(0.0).sqrt().max(SIGMA_C_FLOOR) as f32),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_angle_matches_libm() {
        for i in 0..=2000 {
            let theta = std::f64::consts::PI * i as f64 / 2000.0;
            let (s, c) = theta.sin_cos();
            assert!(
                (angle_fast(s * 3.0, c * 3.0) - s.atan2(c)).abs() < 2e-8,
                "{theta}"
            );
        }
    }

    #[test]
    fn beta_range_and_monotone() {
        assert_eq!(beta(0.0), 1.0);
        assert_eq!(beta(2.0), ETA0);
        let mut last = 1.0;
        for i in 1..100 {
            let b = beta(i as f64 * 0.02);
            assert!(b <= last && b >= ETA0);
            last = b;
        }
    }
}
