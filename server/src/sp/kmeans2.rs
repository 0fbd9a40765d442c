//! 2-means on one node's points (§3.2.1), Mahalanobis or Euclidean, in node-centred f32
//! coordinates. The hot loop: each pass assigns every point and, in the same sweep, gathers
//! the moments of the "right" cluster only; the left one is the node's (fixed) moments minus
//! those. Sums run in f32 over short blocks (registers, no indexed stores) and are flushed to
//! f64, so precision does not depend on the node size.

use rayon::prelude::*;

use super::moments::Moments3;
use super::split::PointRec;

/// 2-means stops after this many passes (§3.2.1).
const MAX_ITERATIONS: usize = 30;
/// ... or when the average distortion changes by less than this, relative to itself: the
/// Mahalanobis distortion is dimensionless already, and taking the Euclidean one relative makes
/// the thesis's 1e-7 independent of the model's units.
const DISTORTION_TOLERANCE: f64 = 1e-7;
/// Mahalanobis covariances get this share of their mean variance added to the diagonal, so a
/// perfectly flat or linear cluster (σ³ = 0) does not make the metric infinite: σ is floored at
/// about 1e-3 of the cluster's RMS width, still weighting the normal direction ~1000×.
const MAHALANOBIS_REGULARIZATION: f64 = 1e-6;
/// Nodes at least this large run each pass on all threads.
const PARALLEL_PASS_MIN: usize = 1 << 16;
const PASS_CHUNK: usize = 1 << 14;
/// f32 partial sums cover this many points before going into f64.
const BLOCK: usize = 128;

#[inline(always)]
pub fn offset(p: [f32; 3], centre: [f32; 3]) -> [f32; 3] {
    [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]]
}

/// An assignment rule the partition can replay exactly.
pub trait Assign: Sync {
    fn goes_right(&self, d: [f32; 3]) -> bool;
}

/// Lower-triangular W (w00, w10, w11, w20, w21, w22) with |W d|² the squared Mahalanobis
/// distance: W = L⁻¹ for the Cholesky factor L of the covariance, so |W d| = ‖S_p T_p d‖ of
/// §3.2.1 without an eigen-decomposition per cluster per pass.
type Whiten = [f32; 6];

#[derive(Clone, Copy, Debug)]
pub struct Mahalanobis {
    centre: [[f32; 3]; 2],
    whiten: [Whiten; 2],
}

impl Mahalanobis {
    /// Both clusters start with the node's own covariance.
    pub fn initial(
        centres: [[f32; 3]; 2],
        node_cov: [[f64; 3]; 3],
        sigma_floor: f64,
    ) -> Option<Self> {
        let w = whitening(node_cov, sigma_floor)?;
        Some(Self {
            centre: centres,
            whiten: [w, w],
        })
    }

    #[inline(always)]
    fn distances(&self, d: [f32; 3]) -> [f32; 2] {
        [0, 1].map(|k| {
            let w = &self.whiten[k];
            let c = &self.centre[k];
            let (x, y, z) = (d[0] - c[0], d[1] - c[1], d[2] - c[2]);
            let a = w[0] * x;
            let b = w[1] * x + w[2] * y;
            let e = w[3] * x + w[4] * y + w[5] * z;
            a * a + b * b + e * e
        })
    }
}

impl Assign for Mahalanobis {
    #[inline(always)]
    fn goes_right(&self, d: [f32; 3]) -> bool {
        let [d0, d1] = self.distances(d);
        d1 < d0
    }
}

/// Euclidean 2-means as the half-space |d − c1|² < |d − c0|² ⇔ d·(c1 − c0) > (|c1|² − |c0|²)/2.
#[derive(Clone, Copy, Debug)]
pub struct Euclidean {
    centre: [[f32; 3]; 2],
    normal: [f32; 3],
    threshold: f32,
}

impl Euclidean {
    pub fn new(centre: [[f32; 3]; 2]) -> Self {
        let [c0, c1] = centre;
        let normal = [c1[0] - c0[0], c1[1] - c0[1], c1[2] - c0[2]];
        let norm2 = |c: [f32; 3]| c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
        Self {
            centre,
            normal,
            threshold: 0.5 * (norm2(c1) - norm2(c0)),
        }
    }
}

impl Assign for Euclidean {
    #[inline(always)]
    fn goes_right(&self, d: [f32; 3]) -> bool {
        d[0] * self.normal[0] + d[1] * self.normal[1] + d[2] * self.normal[2] > self.threshold
    }
}

/// Runs Lloyd passes from `params` and returns the rule whose assignment is final (the caller
/// partitions with it). `node` holds the moments of all points about the same centre.
pub fn mahalanobis_2means(
    recs: &[PointRec],
    centre: [f32; 3],
    node: &Moments3,
    params: Mahalanobis,
    sigma_floor: f64,
) -> Mahalanobis {
    iterate(recs, params, |params| {
        let (right, distortion) = run_pass(recs, centre, params);
        let left = node.minus(&right);
        let next = (left.count > 0 && right.count > 0)
            .then(|| {
                let w0 = whitening(left.covariance(), sigma_floor)?;
                let w1 = whitening(right.covariance(), sigma_floor)?;
                Some(Mahalanobis {
                    centre: [mean_f32(&left), mean_f32(&right)],
                    whiten: [w0, w1],
                })
            })
            .flatten();
        (distortion, next)
    })
}

/// Euclidean Lloyd passes; only first moments are gathered, the distortion follows from them.
pub fn euclidean_2means(
    recs: &[PointRec],
    centre: [f32; 3],
    node: &Moments3,
    params: Euclidean,
) -> Euclidean {
    let sum_sq_total = node.sum_sq[0] + node.sum_sq[1] + node.sum_sq[2];
    iterate(recs, params, |params| {
        let (right, _) = run_pass(recs, centre, params);
        let left = node.minus(&right);
        let c = params.centre.map(|c| c.map(f64::from));
        let term = |m: &Moments3, c: [f64; 3]| {
            m.count as f64 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
                - 2.0 * (m.sum[0] * c[0] + m.sum[1] * c[1] + m.sum[2] * c[2])
        };
        let distortion = sum_sq_total + term(&left, c[0]) + term(&right, c[1]);
        let next = (left.count > 0 && right.count > 0)
            .then(|| Euclidean::new([mean_f32(&left), mean_f32(&right)]));
        (distortion, next)
    })
}

/// The stopping rule shared by both metrics. `step` runs one pass with the given parameters
/// and returns its distortion and the next parameters (`None`: a side emptied or the metric
/// degenerated, so the current assignment is final).
fn iterate<P: Copy>(
    recs: &[PointRec],
    mut params: P,
    mut step: impl FnMut(&P) -> (f64, Option<P>),
) -> P {
    let n = recs.len().max(1) as f64;
    let mut previous: Option<f64> = None;
    for iteration in 0..MAX_ITERATIONS {
        let (distortion, next) = step(&params);
        let average = distortion / n;
        let converged =
            previous.is_some_and(|p| (p - average).abs() <= DISTORTION_TOLERANCE * p.abs());
        match next {
            Some(next) if !converged && iteration + 1 < MAX_ITERATIONS => params = next,
            _ => break,
        }
        previous = Some(average);
    }
    params
}

fn mean_f32(m: &Moments3) -> [f32; 3] {
    m.mean().as_vec3().to_array()
}

/// Points handled side by side, so the arithmetic vectorizes (one SSE register of f32).
const LANES: usize = 4;
type Lanes = [f32; LANES];

/// One pass's work on `LANES` points: node-centred coordinates and a 1.0/0.0 lane mask in,
/// right-cluster sums out. Implemented per metric and monomorphized into `run_pass`.
trait LaneKernel: Sync {
    fn lanes(&self, x: &Lanes, y: &Lanes, z: &Lanes, valid: &Lanes, acc: &mut BlockSums);
}

impl LaneKernel for Mahalanobis {
    #[inline(always)]
    fn lanes(&self, x: &Lanes, y: &Lanes, z: &Lanes, valid: &Lanes, acc: &mut BlockSums) {
        let mut w = [0f32; LANES];
        for i in 0..LANES {
            let [d0, d1] = self.distances([x[i], y[i], z[i]]);
            let right = d1 < d0;
            w[i] = if right { valid[i] } else { 0.0 };
            acc.distortion[i] += if right { d1 } else { d0 } * valid[i];
        }
        acc.add_moments(x, y, z, &w);
    }
}

impl LaneKernel for Euclidean {
    #[inline(always)]
    fn lanes(&self, x: &Lanes, y: &Lanes, z: &Lanes, valid: &Lanes, acc: &mut BlockSums) {
        let mut w = [0f32; LANES];
        for i in 0..LANES {
            w[i] = if self.goes_right([x[i], y[i], z[i]]) {
                valid[i]
            } else {
                0.0
            };
        }
        acc.add_first(x, y, z, &w);
    }
}

/// Per-lane f32 sums of the right cluster over one block: x, y, z, xx, yy, zz, xy, xz, yz,
/// the count (each point weighted 1 if right, else 0) and the distortion of all points.
#[derive(Default)]
struct BlockSums {
    s: [Lanes; 9],
    count: Lanes,
    distortion: Lanes,
}

impl BlockSums {
    #[inline(always)]
    fn add_moments(&mut self, x: &Lanes, y: &Lanes, z: &Lanes, w: &Lanes) {
        for i in 0..LANES {
            let (xw, yw, zw) = (x[i] * w[i], y[i] * w[i], z[i] * w[i]);
            self.s[0][i] += xw;
            self.s[1][i] += yw;
            self.s[2][i] += zw;
            self.s[3][i] += xw * x[i];
            self.s[4][i] += yw * y[i];
            self.s[5][i] += zw * z[i];
            self.s[6][i] += xw * y[i];
            self.s[7][i] += xw * z[i];
            self.s[8][i] += yw * z[i];
            self.count[i] += w[i];
        }
    }

    #[inline(always)]
    fn add_first(&mut self, x: &Lanes, y: &Lanes, z: &Lanes, w: &Lanes) {
        for i in 0..LANES {
            self.s[0][i] += x[i] * w[i];
            self.s[1][i] += y[i] * w[i];
            self.s[2][i] += z[i] * w[i];
            self.count[i] += w[i];
        }
    }

    fn flush_into(&self, m: &mut Moments3, distortion: &mut f64) {
        let total = |lanes: &Lanes| lanes.iter().map(|&v| f64::from(v)).sum::<f64>();
        // Counts per lane are at most BLOCK / LANES, exact in f32.
        m.count += total(&self.count) as u64;
        for k in 0..3 {
            m.sum[k] += total(&self.s[k]);
        }
        for k in 0..6 {
            m.sum_sq[k] += total(&self.s[3 + k]);
        }
        *distortion += total(&self.distortion);
    }
}

/// One pass of `kernel` over all points (in parallel for large nodes): the right cluster's
/// moments and the summed distortion.
fn run_pass<K: LaneKernel>(recs: &[PointRec], centre: [f32; 3], kernel: &K) -> (Moments3, f64) {
    let seq = |chunk: &[PointRec]| {
        let mut m = Moments3::default();
        let mut distortion = 0.0;
        for block in chunk.chunks(BLOCK) {
            let mut acc = BlockSums::default();
            let (groups, rest) = block.as_chunks::<LANES>();
            for g in groups {
                let x = std::array::from_fn(|i| g[i].pos[0] - centre[0]);
                let y = std::array::from_fn(|i| g[i].pos[1] - centre[1]);
                let z = std::array::from_fn(|i| g[i].pos[2] - centre[2]);
                kernel.lanes(&x, &y, &z, &[1.0; LANES], &mut acc);
            }
            if !rest.is_empty() {
                // A short last group, padded with zero-weight lanes.
                let (mut x, mut y, mut z, mut valid) =
                    ([0f32; LANES], [0f32; LANES], [0f32; LANES], [0f32; LANES]);
                for (i, r) in rest.iter().enumerate() {
                    let d = offset(r.pos, centre);
                    (x[i], y[i], z[i], valid[i]) = (d[0], d[1], d[2], 1.0);
                }
                kernel.lanes(&x, &y, &z, &valid, &mut acc);
            }
            acc.flush_into(&mut m, &mut distortion);
        }
        (m, distortion)
    };
    if recs.len() >= PARALLEL_PASS_MIN {
        // Chunk sums are added in chunk order, not in rayon's reduction tree (whose grouping
        // depends on work stealing), so a build gives the same bits on any run.
        let parts: Vec<(Moments3, f64)> = recs.par_chunks(PASS_CHUNK).map(seq).collect();
        parts.iter().fold((Moments3::default(), 0.0), |a, b| {
            (a.0.merge(&b.0), a.1 + b.1)
        })
    } else {
        seq(recs)
    }
}

/// L⁻¹ of the Cholesky factor of the regularized covariance; `None` if it is not positive
/// definite even so (non-finite input).
fn whitening(cov: [[f64; 3]; 3], sigma_floor: f64) -> Option<Whiten> {
    let trace = cov[0][0] + cov[1][1] + cov[2][2];
    let eps = MAHALANOBIS_REGULARIZATION * trace / 3.0 + sigma_floor * sigma_floor;
    let a = |i: usize, j: usize| cov[i][j] + if i == j { eps } else { 0.0 };
    let l00 = a(0, 0).sqrt();
    let l10 = a(1, 0) / l00;
    let l20 = a(2, 0) / l00;
    let l11 = (a(1, 1) - l10 * l10).sqrt();
    let l21 = (a(2, 1) - l20 * l10) / l11;
    let l22 = (a(2, 2) - l20 * l20 - l21 * l21).sqrt();
    if ![l00, l11, l22].iter().all(|l| l.is_finite() && *l > 0.0)
        || !l10.is_finite()
        || !l21.is_finite()
    {
        return None;
    }
    let m00 = 1.0 / l00;
    let m11 = 1.0 / l11;
    let m22 = 1.0 / l22;
    let m10 = -l10 * m00 / l11;
    let m20 = -(l20 * m00 + l21 * m10) / l22;
    let m21 = -l21 * m11 / l22;
    Some([m00, m10, m11, m20, m21, m22].map(|m| m as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn whitening_inverts_covariance() {
        let cov = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let w = whitening(cov, 0.0).map(|w| w.map(f64::from)).unwrap();
        // |W d|² = dᵀ Σ⁻¹ d for all d ⇔ Wᵀ W Σ = I.
        let wm = [[w[0], 0.0, 0.0], [w[1], w[2], 0.0], [w[3], w[4], w[5]]];
        for col in 0..3 {
            let wsd: Vec<f64> = (0..3)
                .map(|r| (0..3).map(|c| wm[r][c] * cov[c][col]).sum())
                .collect();
            for row in 0..3 {
                let v: f64 = (0..3).map(|k| wm[k][row] * wsd[k]).sum();
                let expected = if row == col { 1.0 } else { 0.0 };
                assert!((v - expected).abs() < 1e-5, "{row} {col} {v}");
            }
        }
    }

    #[test]
    fn euclidean_rule_is_the_bisector() {
        let e = Euclidean::new([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
        assert!(e.goes_right([1.1, 5.0, -3.0]) && !e.goes_right([0.9, 5.0, -3.0]));
    }
}
