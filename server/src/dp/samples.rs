//! Sampling a surface into differential points (§3.1.1): the vertices of a triangle mesh with
//! their estimated curvatures, or a uniform (u, v) grid on every Bezier patch with exact
//! curvatures. Besides the DPs it keeps what the later steps need: a triangle mesh whose
//! vertices are the DPs (for the undersampling fix, §3.1.2), the initial neighbour candidates
//! (one-ring; or the 24 grid neighbours within a patch, §3.1.3) and the patch of each DP
//! (simplification stays within a patch).

use cas_protocol::dp::DpNode;
use glam::{DVec3, Vec3};

use super::bpt::PatchSet;
use super::error::DpError;
use super::frame::Principal;
use super::mesh_curvature::mesh_curvature;
use crate::import::PointCloud;

/// DPs sampled from one surface, before rectangles are sized and before simplification.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    /// Rectangles are zero here; [`super::rect`] sizes them.
    pub nodes: Vec<DpNode>,
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles over the DPs (indices into `nodes`).
    pub faces: Vec<[u32; 3]>,
    /// Initial neighbour candidates of each DP (symmetric).
    pub candidates: Vec<Vec<u32>>,
    /// Patch of each DP (0 for mesh input): DPs of different patches are never neighbours.
    pub patch: Vec<u32>,
    pub umbilics: usize,
    /// Mesh vertices that gave no DP (isolated or only on degenerate faces).
    pub skipped_vertices: usize,
    pub degenerate_faces: usize,
}

fn dp_of(position: DVec3, principal: &Principal) -> DpNode {
    DpNode {
        position: position.as_vec3(),
        dir_u: principal.dir_u.as_vec3(),
        dir_v: principal.dir_v.as_vec3(),
        lambda_u: principal.lambda_u as f32,
        lambda_v: principal.lambda_v as f32,
        half_extent: [0.0; 2],
    }
}

/// |λ| below this is "flat" for the umbilic direction rule: 10⁻⁶ of 1 / (model size).
pub fn flat_curvature(diagonal: f64) -> f64 {
    1e-6 / diagonal.max(f64::MIN_POSITIVE)
}

/// One DP per mesh vertex that has a valid face; faces are re-indexed onto the DPs.
pub fn sample_mesh(cloud: &PointCloud) -> Result<Samples, DpError> {
    let faces = cloud.faces.as_deref().ok_or(DpError::Mesh(
        "input has no faces; differential points need a surface".into(),
    ))?;
    if cloud
        .colors
        .as_ref()
        .is_some_and(|c| c.len() != cloud.positions.len())
    {
        return Err(DpError::Mesh(
            "colour count differs from vertex count".into(),
        ));
    }
    let diagonal = bbox_diagonal(cloud.positions.iter().map(|p| Vec3::from(*p)));
    let curvature = mesh_curvature(&cloud.positions, faces, flat_curvature(diagonal))?;
    let mut dp_index = vec![u32::MAX; cloud.positions.len()];
    let mut samples = Samples {
        degenerate_faces: curvature.degenerate_faces,
        ..Samples::default()
    };
    let mut colors = cloud.colors.as_ref().map(|_| Vec::new());
    for (v, principal) in curvature.principal.iter().enumerate() {
        let Some(principal) = principal else {
            samples.skipped_vertices += 1;
            continue;
        };
        dp_index[v] = samples.nodes.len() as u32;
        let p = cloud.positions[v];
        samples.nodes.push(dp_of(
            DVec3::new(p[0].into(), p[1].into(), p[2].into()),
            principal,
        ));
        samples.umbilics += usize::from(principal.umbilic);
        if let (Some(out), Some(input)) = (colors.as_mut(), cloud.colors.as_ref()) {
            out.push(input[v]);
        }
    }
    if samples.nodes.is_empty() {
        return Err(DpError::Empty("no vertex lies on a non-degenerate face"));
    }
    samples.colors = colors;
    samples.faces = curvature
        .faces
        .iter()
        .filter_map(|f| {
            let mapped = f.map(|i| dp_index[i as usize]);
            mapped.iter().all(|&i| i != u32::MAX).then_some(mapped)
        })
        .collect();
    samples.candidates = one_rings(samples.nodes.len(), &samples.faces);
    samples.patch = vec![0; samples.nodes.len()];
    Ok(samples)
}

fn one_rings(count: usize, faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut rings = vec![Vec::new(); count];
    for face in faces {
        for k in 0..3 {
            let (a, b) = (face[k], face[(k + 1) % 3]);
            rings[a as usize].push(b);
            rings[b as usize].push(a);
        }
    }
    for ring in &mut rings {
        ring.sort_unstable();
        ring.dedup();
    }
    rings
}

/// Most samples a patch build may take: a build holds about [`BUILD_BYTES_PER_SAMPLE`] per
/// sample until it is simplified, so this keeps it near 2.5 GiB.
pub const MAX_PATCH_SAMPLES: u64 = 1 << 22;
/// Peak build memory per sample, measured on the teapot (100 MB for 156,800 samples).
pub const BUILD_BYTES_PER_SAMPLE: u64 = 640;

/// A uniform `n × n` grid per patch (u, v = i / (n − 1)); neighbours are the 24 grid
/// neighbours in the same patch.
pub fn sample_patches(set: &PatchSet, per_side: u32) -> Result<Samples, DpError> {
    if per_side < 2 {
        return Err(DpError::BadParam {
            name: "patch_samples",
            value: per_side.into(),
            reason: "need at least 2 per side",
        });
    }
    if set.patches.is_empty() {
        return Err(DpError::Empty("patch file has no patches"));
    }
    let samples = set.patches.len() as u64 * u64::from(per_side).pow(2);
    if samples > MAX_PATCH_SAMPLES {
        return Err(DpError::TooManySamples {
            per_side,
            patches: set.patches.len(),
            samples,
            estimated_mib: samples.saturating_mul(BUILD_BYTES_PER_SAMPLE) >> 20,
            max_samples: MAX_PATCH_SAMPLES,
            max_per_side: (MAX_PATCH_SAMPLES as f64 / set.patches.len() as f64).sqrt() as u32,
        });
    }
    let n = per_side as usize;
    let diagonal = bbox_diagonal(
        set.patches
            .iter()
            .flat_map(|p| p.control.iter().map(|c| DVec3::from(*c).as_vec3())),
    );
    let flat = flat_curvature(diagonal);
    let mut samples = Samples::default();
    for (patch_index, patch) in set.patches.iter().enumerate() {
        let base = samples.nodes.len() as u32;
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64);
                let point = patch.principal_at(u, v, flat).ok_or(DpError::BadParam {
                    name: "patch",
                    value: patch_index as f64,
                    reason: "patch is degenerate (collapsed to a curve or point)",
                })?;
                samples.nodes.push(dp_of(point.position, &point.principal));
                samples.umbilics += usize::from(point.principal.umbilic);
                samples.patch.push(patch_index as u32);
            }
        }
        let at = |i: usize, j: usize| base + (i * n + j) as u32;
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                samples
                    .faces
                    .push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                samples
                    .faces
                    .push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        for i in 0..n {
            for j in 0..n {
                let mut ring = Vec::with_capacity(24);
                for di in -2i64..=2 {
                    for dj in -2i64..=2 {
                        let (ii, jj) = (i as i64 + di, j as i64 + dj);
                        if (di, dj) != (0, 0)
                            && (0..n as i64).contains(&ii)
                            && (0..n as i64).contains(&jj)
                        {
                            ring.push(at(ii as usize, jj as usize));
                        }
                    }
                }
                samples.candidates.push(ring);
            }
        }
    }
    Ok(samples)
}

pub fn bbox_diagonal(points: impl Iterator<Item = Vec3>) -> f64 {
    let (lo, hi) = points.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p), hi.max(p))
    });
    if lo.is_finite() && hi.is_finite() {
        f64::from((hi - lo).length())
    } else {
        0.0
    }
}
