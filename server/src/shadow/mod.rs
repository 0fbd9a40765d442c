//! Hierarchical hard and soft shadows from statistical points (thesis chapter 7, §7.3): the
//! PCA nodes are the occluders, with no surface reconstruction and no shadow map. A query is
//! the mean of a node; it is shadowed when a subtree hanging off its path to the root holds a
//! leaf within τ_d (Mahalanobis) of the segment to the light, or a flat enough inner node
//! (c(n) ≤ τ_c). Soft shadows count the unoccluded rays to sample points on a spherical light.
//!
//! The computation runs on whichever node statistics it is given: [`OccluderTree::from_archive`]
//! uses the decoded records (what the server streams and a client draws),
//! [`OccluderTree::from_sp_tree`] the builder's unquantized ones. It is object-space and
//! view-independent, parallel over query chunks (rayon), and cancellable between chunks.

mod hard;
mod light;
mod occluder;
pub mod service;
mod soft;
#[cfg(test)]
mod tests;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use cas_protocol::sp::CodecError;
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

pub use light::{Light, MAX_ANGULAR_RADIUS_RAD, sphere_samples};
pub use occluder::{OccluderTree, SubtreeBound};
pub use soft::RayMask;

/// τ_d of §7.3: a node farther than this (in its own σ) from a light ray does not occlude it
/// (a confidence interval of 99.7 %).
pub const TAU_D: f32 = 3.5;
/// τ_c of §7.3: a node whose σ_p³ is at most this share of the model's extent is flat enough
/// to be an occluder without looking at its children.
pub const TAU_C: f32 = 1e-4;
/// The default [`ShadowParams::tau_flat`]: √3.
pub const TAU_FLAT: f32 = 1.732_050_8;
/// The default [`ShadowParams::query_offset`].
pub const QUERY_OFFSET: f32 = 1.0;
/// The largest accepted query offset: past τ_d the query point leaves its own node.
pub const MAX_QUERY_OFFSET: f32 = TAU_D;
/// Sample points on a spherical light (§7.4).
pub const DEFAULT_LIGHT_SAMPLES: usize = 40;
/// The most light samples a soft-shadow query tracks (its occluded-ray mask is this wide).
pub const MAX_LIGHT_SAMPLES: usize = 256;
/// Queries per parallel work unit. Consecutive queries of the in-order cut are neighbours, so
/// a chunk keeps the last-occluder cache warm; it is also how often cancellation is checked.
const CHUNK: usize = 512;

#[derive(Debug, Error)]
pub enum ShadowError {
    #[error("the tree has no nodes")]
    EmptyTree,
    #[error("bad tree: {0}")]
    Topology(&'static str),
    #[error("shadows need a statistical point archive; this one holds differential points")]
    NotStatistical,
    #[error("node {index}: {error}")]
    Decode { index: usize, error: CodecError },
    #[error("bad light: {0}")]
    BadLight(&'static str),
    #[error("soft shadows take 1..={MAX_LIGHT_SAMPLES} light samples, not {0}")]
    BadSamples(usize),
    #[error("soft shadows need a light with a size (a radius > 0)")]
    PointLightSoft,
    #[error("τ_c must be a finite number ≥ 0, not {0}")]
    BadTauC(f32),
    #[error("the query offset must be within 0..={MAX_QUERY_OFFSET} σ, not {0}")]
    BadOffset(f32),
    #[error("τ_flat must be within 0..=τ_d (3.5), not {0}")]
    BadTauFlat(f32),
    #[error("the query σ threshold must be a finite number ≥ 0, not {0}")]
    BadSigma(f32),
    #[error("node {0} is not in the tree")]
    NoSuchNode(u32),
    #[error("cancelled")]
    Cancelled,
    #[error("the model cannot cast shadows: {0}")]
    Model(String),
}

/// What is computed for each query node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMode {
    /// Visible (1) or not (0) from the light's centre (Fig 7.3).
    Hard,
    /// The visible share of the light's sample rays, hierarchically (§7.3, Fig 7.4).
    Soft,
    /// The same share by a hard query per light ray: what the hierarchical test saves on.
    SoftPerRay,
}

/// Settings of a shadow computation.
#[derive(Clone, Copy, Debug)]
pub struct ShadowParams {
    pub tau_c: f32,
    /// How far (in σ) from a flat inner node a ray must pass to be occluded by it without
    /// looking at its children. The thesis uses τ_d; a flat node's 3.5σ ellipse is twice the
    /// size of the patch it stands for (a uniform square of side s has σ = s/√12), so its
    /// shadow grew by half the node on every side. √3 is the inscribed radius of that square:
    /// rays within it are certainly blocked, the others go to the children.
    pub tau_flat: f32,
    /// How an inner node bounds its subtree when pruning.
    pub bound: SubtreeBound,
    /// The shadow bias of [`query_point`], in σ_p¹ of the query node (the thesis: 0).
    pub query_offset: f32,
    /// Sample points on the light for soft shadows.
    pub light_samples: usize,
    /// Query points facing away from the light are shadowed without a test (§7.4: the thesis
    /// did not do it, since isosurfaces may have no side; it measured −40 % when it did). It
    /// trusts the normals' sign: the importer orients the normals it estimates, but keeps a
    /// file's own, which may point inward (the horse's do), so it is off by default.
    pub cull_back_faces: bool,
    /// Try the last occluder first (§7.3).
    pub occluder_cache: bool,
}

impl Default for ShadowParams {
    fn default() -> Self {
        Self {
            tau_c: TAU_C,
            tau_flat: TAU_FLAT,
            bound: SubtreeBound::Conservative,
            query_offset: QUERY_OFFSET,
            light_samples: DEFAULT_LIGHT_SAMPLES,
            cull_back_faces: false,
            occluder_cache: true,
        }
    }
}

impl ShadowParams {
    /// The thesis' settings exactly: flat nodes occlude within τ_d, inner nodes prune at τ_d,
    /// queries from the node's mean, no back-face culling.
    pub fn thesis() -> Self {
        Self {
            tau_flat: TAU_D,
            bound: SubtreeBound::Gaussian,
            query_offset: 0.0,
            ..Self::default()
        }
    }

    fn validate(&self, mode: ShadowMode, light: &Light) -> Result<(), ShadowError> {
        if !(self.tau_c.is_finite() && self.tau_c >= 0.0) {
            return Err(ShadowError::BadTauC(self.tau_c));
        }
        if !(self.query_offset.is_finite() && (0.0..=MAX_QUERY_OFFSET).contains(&self.query_offset))
        {
            return Err(ShadowError::BadOffset(self.query_offset));
        }
        if !(self.tau_flat.is_finite() && (0.0..=TAU_D).contains(&self.tau_flat)) {
            return Err(ShadowError::BadTauFlat(self.tau_flat));
        }
        if mode != ShadowMode::Hard {
            if !(1..=MAX_LIGHT_SAMPLES).contains(&self.light_samples) {
                return Err(ShadowError::BadSamples(self.light_samples));
            }
            if !light.is_area() {
                return Err(ShadowError::PointLightSoft);
            }
        }
        Ok(())
    }
}

/// Which nodes are queried.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QueryCut {
    /// Every leaf (the thesis' Table 7.1).
    Leaves,
    /// The nodes reached going down from the root until a leaf or ‖σ_p‖ below this (model
    /// units): the user's accuracy threshold of §7.3.
    Sigma(f32),
}

/// The query cut in in-order (left to right), so that neighbours in the list are neighbours
/// on the surface and the occluder cache pays.
pub fn query_cut(tree: &OccluderTree, cut: QueryCut) -> Result<Vec<u32>, ShadowError> {
    let threshold = match cut {
        QueryCut::Leaves => 0.0,
        QueryCut::Sigma(s) if s.is_finite() && s >= 0.0 => s,
        QueryCut::Sigma(s) => return Err(ShadowError::BadSigma(s)),
    };
    let mut out = Vec::new();
    let mut stack = vec![0u32];
    while let Some(node) = stack.pop() {
        match tree.children(node) {
            Some([a, b]) if tree.sigma_norm(node) >= threshold => {
                stack.push(b);
                stack.push(a);
            }
            _ => out.push(node),
        }
    }
    Ok(out)
}

/// Counts of one computation (Table 7.1's rows).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ShadowStats {
    pub queries: u64,
    /// Queries not fully lit (hard: shadowed; soft: some ray occluded).
    pub occluded: u64,
    /// Queries back-face culled (counted as occluded, with no test).
    pub culled: u64,
    pub tests_occluded: u64,
    pub tests_unoccluded: u64,
    pub seconds: f64,
}

impl ShadowStats {
    fn add(&mut self, other: &ShadowStats) {
        self.queries += other.queries;
        self.occluded += other.occluded;
        self.culled += other.culled;
        self.tests_occluded += other.tests_occluded;
        self.tests_unoccluded += other.tests_unoccluded;
    }

    fn ratio(tests: u64, queries: u64) -> f64 {
        if queries == 0 {
            0.0
        } else {
            tests as f64 / queries as f64
        }
    }

    /// Average tests per occluded query (culled ones excluded).
    pub fn tests_per_occluded(&self) -> f64 {
        Self::ratio(self.tests_occluded, self.occluded - self.culled)
    }

    pub fn tests_per_unoccluded(&self) -> f64 {
        Self::ratio(self.tests_unoccluded, self.queries - self.occluded)
    }

    pub fn tests_per_query(&self) -> f64 {
        Self::ratio(self.tests_occluded + self.tests_unoccluded, self.queries)
    }
}

/// The visibility of each queried node: 1 lit, 0 shadowed, in between for soft shadows.
#[derive(Clone, Debug)]
pub struct ShadowMap {
    pub nodes: Vec<u32>,
    pub visibility: Vec<f32>,
    pub stats: ShadowStats,
}

/// Computes the visibility of `nodes` from `light`. `cancel` is polled between chunks; when it
/// is set the computation stops with [`ShadowError::Cancelled`].
pub fn compute(
    tree: &OccluderTree,
    light: &Light,
    params: &ShadowParams,
    mode: ShadowMode,
    nodes: &[u32],
    cancel: &AtomicBool,
) -> Result<ShadowMap, ShadowError> {
    let light = light.validated()?;
    params.validate(mode, &light)?;
    if let Some(&bad) = nodes.iter().find(|&&n| n as usize >= tree.len()) {
        return Err(ShadowError::NoSuchNode(bad));
    }
    let started = Instant::now();
    let unit = sphere_samples(if mode == ShadowMode::Hard {
        0
    } else {
        params.light_samples
    });
    let far_m = tree.far_m();
    let chunks: Option<Vec<(Vec<f32>, ShadowStats)>> = nodes
        .par_chunks(CHUNK)
        .map(|chunk| {
            if cancel.load(Ordering::Relaxed) {
                return None;
            }
            let mut stats = ShadowStats::default();
            let mut cache = None;
            let mut samples = Vec::with_capacity(unit.len());
            let visibility = chunk
                .iter()
                .map(|&q| {
                    let p = query_point(tree, params, q, &light);
                    let (centre, radius_m) = light.sphere_from(p, far_m);
                    stats.queries += 1;
                    if params.cull_back_faces
                        && tree.normal(q).dot(centre - p) <= -radius_m * tree.normal(q).length()
                    {
                        stats.occluded += 1;
                        stats.culled += 1;
                        return 0.0;
                    }
                    let mut tests = 0u64;
                    let v = match mode {
                        ShadowMode::Hard => {
                            let shadowed = hard::is_shadowed(
                                tree, params, q, p, centre, &mut cache, &mut tests,
                            );
                            if shadowed { 0.0 } else { 1.0 }
                        }
                        ShadowMode::Soft | ShadowMode::SoftPerRay => {
                            samples.clear();
                            samples.extend(unit.iter().map(|&s| centre + s * radius_m));
                            if mode == ShadowMode::Soft {
                                let view = soft::LightView {
                                    centre,
                                    radius_m,
                                    samples: &samples,
                                };
                                soft::visible_fraction(tree, params, q, p, &view, &mut tests)
                            } else {
                                per_ray_fraction(tree, params, q, p, &samples, &mut tests)
                            }
                        }
                    };
                    if v < 1.0 {
                        stats.occluded += 1;
                        stats.tests_occluded += tests;
                    } else {
                        stats.tests_unoccluded += tests;
                    }
                    v
                })
                .collect();
            Some((visibility, stats))
        })
        .collect();
    let chunks = chunks.ok_or(ShadowError::Cancelled)?;
    let mut stats = ShadowStats::default();
    let mut visibility = Vec::with_capacity(nodes.len());
    for (v, s) in chunks {
        visibility.extend(v);
        stats.add(&s);
    }
    stats.seconds = started.elapsed().as_secs_f64();
    Ok(ShadowMap {
        nodes: nodes.to_vec(),
        visibility,
        stats,
    })
}

/// Where a query node's visibility is tested from: its mean, moved by
/// [`ShadowParams::query_offset`] × σ_p¹ along its mean normal, to the side of its tangent
/// plane the light is on (a shadow bias). The mean of a curved patch lies below the surface
/// it stands for, and the 3.5σ ellipsoids of its neighbours reach over it, so from the mean
/// itself the neighbours shadow lit surface in a speckle ("shadow acne"). The side is the
/// light's, not the normal's, so that normals a file gives inward do not bury every query.
pub fn query_point(tree: &OccluderTree, params: &ShadowParams, node: u32, light: &Light) -> Vec3 {
    let mu = tree.mean(node);
    let n = tree.normal(node);
    let (centre, _) = light.sphere_from(mu, tree.far_m());
    let side = if n.dot(centre - mu) >= 0.0 { 1.0 } else { -1.0 };
    mu + n * (side * params.query_offset * tree.sigma1(node))
}

/// Soft shadows the brute-force way: one hard query per light ray (no occluder cache, so
/// that each ray is tested on its own).
fn per_ray_fraction(
    tree: &OccluderTree,
    params: &ShadowParams,
    query: u32,
    p: Vec3,
    samples: &[Vec3],
    tests: &mut u64,
) -> f32 {
    let no_cache = ShadowParams {
        occluder_cache: false,
        ..*params
    };
    let lit = samples
        .iter()
        .filter(|&&s| !hard::is_shadowed(tree, &no_cache, query, p, s, &mut None, tests))
        .count();
    lit as f32 / samples.len().max(1) as f32
}
