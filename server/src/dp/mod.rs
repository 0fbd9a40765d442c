//! The differential point builder (thesis §2.2, §3.1, §4.1): from a triangle mesh or bicubic
//! Bezier patches to a simplified, hierarchically organised, encodable set of DPs.
//!
//! Pipeline of [`build_dp_set`]:
//! 1. sampling and curvature (§3.1.1, [`samples`]): mesh vertices with Rusinkiewicz's
//!    per-face tensor estimate ([`mesh_curvature`]), or a uniform (u, v) grid per patch with
//!    exact curvatures from the fundamental forms ([`bezier`]), after orienting the patches
//!    alike ([`orient`]); umbilics get the axis rule;
//! 2. rectangles from ε and δ (§2.2) and the undersampling fix (§3.1.2, [`rect`]);
//! 3. greedy simplification (§3.1.3, [`simplify`], [`geometry`]), within patches;
//! 4. a breadth-first binary tree whose every node is a DP, with bounds and normal cones
//!    ([`tree`]), so the streaming server culls and refines DPs like statistical points;
//! 5. the codec parameters, and [`encode_dp_set`] / [`decode_dp_set`] ([`set_codec`]).
//!
//! The DP format itself and the per-pixel normal a renderer evaluates (eq. 5.3) are in
//! `cas_protocol::dp`.
//!
//! # Storing a [`DpSet`] in a `.cas` archive (kind differential)
//!
//! [`archive_parts`] gives the parts (format in `crate::archive`): the tree has the archive's
//! topology rule (breadth-first, first children 1, 3, 5, …); point counts are leaf DPs per
//! node; the node records are every node's record in one colour-grouped block. A server
//! forwards record bytes unchanged through `cas_protocol::dp::GroupWriter` (one block per
//! delta op, grouped by colour); bounds and cones come from [`tree::compute_bounds`] on the
//! decoded nodes.

mod archive_parts;
pub mod bezier;
pub mod bpt;
mod error;
pub mod frame;
pub mod geometry;
mod indexed_heap;
pub mod mesh_curvature;
pub mod orient;
pub mod rect;
pub mod samples;
pub mod set_codec;
pub mod simplify;
pub mod tree;

use std::time::Instant;

use cas_protocol::QuantParams;
use cas_protocol::dp::DpCodecParams;
use glam::Vec3;

pub use archive_parts::archive_parts;
pub use bpt::{PatchSet, parse_bpt, read_bpt};
pub use error::DpError;
pub use set_codec::{DecodedDpSet, FLOAT_DP_BYTES, decode_dp_set, encode_dp_set};
pub use tree::DpTree;

use crate::import::PointCloud;

/// Builder settings (CLI `build --kind differential`).
#[derive(Clone, Debug)]
pub struct DpParams {
    /// Maximum principal error ε, 0 < ε ≤ 1 (§2.2).
    pub epsilon: f32,
    /// Maximum principal width δ in model units; `None`: 1 % of the bounding-box diagonal.
    pub delta: Option<f32>,
    /// Samples per side of each patch's uniform (u, v) grid (70 gives the thesis' 156,800
    /// teapot DPs).
    pub patch_samples: u32,
    /// Run the simplification of §3.1.3.
    pub simplify: bool,
    /// Scale-down of the rectangles inside the simplification tests (0.15 in the thesis).
    pub shrink: f32,
    /// Apply the undersampling fix of §3.1.2.
    pub undersampling_fix: bool,
}

impl Default for DpParams {
    fn default() -> Self {
        Self {
            epsilon: 0.01,
            delta: None,
            patch_samples: 70,
            simplify: true,
            shrink: 0.15,
            undersampling_fix: true,
        }
    }
}

/// What the DPs are sampled from.
#[derive(Clone, Copy, Debug)]
pub enum DpInput<'a> {
    /// A triangle mesh (`faces` required).
    Mesh(&'a PointCloud),
    /// Bicubic Bezier patches.
    Patches(&'a PatchSet),
}

/// Counts and timings of one build (Table 6.1 and `inspect`).
#[derive(Clone, Debug, Default)]
pub struct DpStats {
    /// DPs sampled (before simplification).
    pub sampled: usize,
    /// DPs left after simplification (the tree's leaves).
    pub simplified: usize,
    pub umbilics: usize,
    /// Rectangles enlarged by the undersampling fix.
    pub enlarged: usize,
    pub skipped_vertices: usize,
    pub degenerate_faces: usize,
    /// Patches transposed to orient them like their neighbours and outwards ([`orient`]).
    pub flipped_patches: usize,
    /// δ used (model units).
    pub delta: f32,
    pub sampling_s: f64,
    pub simplify_s: f64,
    pub tree_s: f64,
}

/// A built DP model: the tree, the parameters to encode it, and the build statistics.
#[derive(Clone, Debug)]
pub struct DpSet {
    /// Offset (input world = local + offset) and the box positions are quantized over.
    pub quant: QuantParams,
    pub codec: DpCodecParams,
    pub tree: DpTree,
    pub stats: DpStats,
}

/// Samples, sizes, simplifies and organises the DPs of `input`.
pub fn build_dp_set(input: DpInput<'_>, params: &DpParams) -> Result<DpSet, DpError> {
    if !(params.epsilon > 0.0 && params.epsilon <= 1.0) {
        return Err(DpError::BadParam {
            name: "epsilon",
            value: params.epsilon.into(),
            reason: "must be in (0, 1]",
        });
    }
    if !(0.0..1.0).contains(&params.shrink) {
        return Err(DpError::BadParam {
            name: "shrink",
            value: params.shrink.into(),
            reason: "must be in [0, 1)",
        });
    }
    let start = Instant::now();
    let mut flipped_patches = 0;
    let (mut samples, offset) = match input {
        DpInput::Mesh(cloud) => (samples::sample_mesh(cloud)?, cloud.offset),
        DpInput::Patches(set) => {
            let (oriented, flipped) = orient::orient_patches(set);
            flipped_patches = flipped;
            (
                samples::sample_patches(&oriented, params.patch_samples)?,
                [0.0; 3],
            )
        }
    };
    let diagonal = samples::bbox_diagonal(samples.nodes.iter().map(|n| n.position));
    let delta = params.delta.unwrap_or(0.01 * diagonal as f32);
    if !(delta.is_finite() && delta > 0.0) {
        return Err(DpError::BadParam {
            name: "delta",
            value: delta.into(),
            reason: "must be positive (or the model is a point)",
        });
    }
    rect::size_from_curvature(&mut samples, params.epsilon, delta);
    let enlarged = if params.undersampling_fix {
        rect::fix_undersampling(&mut samples)
    } else {
        0
    };
    let sampling_s = start.elapsed().as_secs_f64();

    let start = Instant::now();
    let kept: Vec<u32> = if params.simplify {
        simplify::simplify(&samples.nodes, &samples.candidates, params.shrink)
    } else {
        (0..samples.nodes.len() as u32).collect()
    };
    let simplify_s = start.elapsed().as_secs_f64();

    let start = Instant::now();
    let leaves: Vec<_> = kept.iter().map(|&i| samples.nodes[i as usize]).collect();
    let colors: Option<Vec<[u8; 3]>> = samples
        .colors
        .as_ref()
        .map(|c| kept.iter().map(|&i| c[i as usize]).collect());
    let tree = tree::build_tree(
        &leaves,
        colors.as_deref(),
        samples::flat_curvature(diagonal),
    );
    let tree_s = start.elapsed().as_secs_f64();

    let (lo, hi) = tree
        .nodes
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), n| {
            (lo.min(n.position), hi.max(n.position))
        });
    let quant = QuantParams {
        offset,
        bbox_min: lo.to_array(),
        bbox_max: hi.to_array(),
    };
    let codec = DpCodecParams::fit(&tree.nodes, params.epsilon, delta);
    let stats = DpStats {
        sampled: samples.nodes.len(),
        simplified: leaves.len(),
        umbilics: samples.umbilics,
        enlarged,
        skipped_vertices: samples.skipped_vertices,
        degenerate_faces: samples.degenerate_faces,
        flipped_patches,
        delta,
        sampling_s,
        simplify_s,
        tree_s,
    };
    Ok(DpSet {
        quant,
        codec,
        tree,
        stats,
    })
}
