//! Quality of an archive against its input (thesis §6.2.3). At a cut, every node generates as
//! many points as it represents (quasi-random, as a client would), and three distances are
//! measured, each reported as RMS and as PSNR = 20·log10(bbox diagonal / RMS):
//!
//! - the thesis measure: each generated point to the nearest *original point of its node*
//!   (found through the archive's point map; without one, to the nearest input point of the
//!   whole model, and the report says so);
//! - point-to-plane (MPEG D2 style): each generated point to the tangent plane of its nearest
//!   input point over the whole model, using that point's normal. The thesis measure has a floor
//!   set by the input's own sample spacing; this one does not;
//! - reverse: each input point to the nearest generated point, so holes count too.
//!
//! Bits per vertex count the cut's node records only; the codebooks are reported separately.
//!
//! Two attribute measures go with the thesis one, over the same matches (each generated point
//! and its nearest original): the mean angle between their normals, and the PSNR of their
//! colours (8-bit peak). With [`Pca::Unified`] each cut node's normals and colours are
//! generated conditioned on position, with correlations estimated from the node's own points
//! (`crate::sp::unified`): what a unified node would give before its correlations are
//! quantized.

mod cut;
mod measure;
pub mod nearest;
pub mod points;

use std::borrow::Cow;

use cas_protocol::sp::SpDecoder;
use cas_protocol::sp::codec::CodecError;
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

use crate::archive::{Archive, ArchiveError};
use crate::import::PointCloud;
pub use cut::{SplitPriority, cut_at_level, greedy_cut};
use measure::{CutContext, plane_dist2};
use nearest::PointIndex;

#[derive(Debug, Error)]
pub enum EvalError {
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error("{path}: node {index}: {source}")]
    Decode {
        path: String,
        index: usize,
        source: CodecError,
    },
    #[error(
        "the input has {input} points but the archive was built from {archive}; evaluate against \
         the same input files"
    )]
    InputMismatch { input: usize, archive: u64 },
    #[error("the input has no points")]
    EmptyInput,
    #[error(
        "{path} has no point map: unified nodes are estimated from each node's own points; \
         rebuild the archive without --no-point-map"
    )]
    UnifiedNeedsPointMap { path: String },
    #[error(
        "{path} holds differential points; eval measures statistical-point archives (build one \
         with --kind statistical)"
    )]
    Differential { path: String },
}

/// How cut nodes generate their attributes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Pca {
    /// Three independent Gaussians, as stored (§3.2.2).
    #[default]
    Separate,
    /// Normal and colour conditioned on position (the unified Gaussian of §2.3.1), with
    /// correlations from the node's own points, unquantized, for every cut node.
    Unified,
    /// As the archive was built (`build --pca`): its unified nodes with their stored
    /// correlations, the rest separate. Reported as `Separate` for an archive without any.
    AsBuilt,
}

/// Which original points the thesis measure matches against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Matching {
    /// The node's own input points, through the point map (the thesis measure).
    NodePoints,
    /// Any input point of the model: the archive has no point map.
    WholeModel,
}

/// One evaluated cut. Field names are part of the CLI's JSON contract.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalReport {
    pub level: u32,
    pub nodes_in_cut: usize,
    pub generated_points: u64,
    /// Thesis measure, model-local units.
    pub rms: f64,
    pub psnr_db: f64,
    pub rms_plane: f64,
    pub psnr_plane_db: f64,
    pub rms_reverse: f64,
    pub psnr_reverse_db: f64,
    /// Mean angle between a generated point's normal and its match's; `None` when the input
    /// has no normals.
    pub normal_error_deg: Option<f64>,
    /// Generated colours against their matches', 8-bit peak; `None` without colour on both.
    pub color_psnr_db: Option<f64>,
    pub pca: Pca,
    /// Node bytes of the cut × 8 / input points.
    pub bits_per_vertex: f64,
    /// Codebook bytes as stored (f32 entries), not in `bits_per_vertex`.
    pub codebook_bytes: u64,
    /// Bounding-box diagonal of the input: the PSNR peak.
    pub peak: f64,
    pub matching: Matching,
    /// How the cut was chosen: `level`, or `greedy-thickness` / `greedy-size` for a
    /// bit-budget cut (then `level` is its deepest node).
    pub selection: &'static str,
}

/// Which cut to measure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CutSpec {
    /// Every node at this depth plus shallower leaves; `None`: all leaves.
    Level(Option<u32>),
    /// The greedy cut ([`greedy_cut`]) whose node records take at most this many bits per
    /// input point.
    Bits {
        bits_per_vertex: f64,
        priority: SplitPriority,
    },
}

/// Moves `cloud` into the archive's frame (its offset may differ from the archive's by
/// float rounding of the import, or entirely if another tool produced it).
pub fn reference_positions<'a>(archive: &Archive, cloud: &'a PointCloud) -> Cow<'a, [[f32; 3]]> {
    positions_relative_to(cloud, archive.codec().quant.offset)
}

/// `cloud`'s positions in the frame whose origin is `origin` in `cloud`'s world coordinates
/// (each import picks its own offset); borrowed when that is the cloud's own frame.
pub fn positions_relative_to(cloud: &PointCloud, origin: [f64; 3]) -> Cow<'_, [[f32; 3]]> {
    let delta = [0, 1, 2].map(|k| cloud.offset[k] - origin[k]);
    if delta == [0.0; 3] {
        Cow::Borrowed(&cloud.positions)
    } else {
        Cow::Owned(
            cloud
                .positions
                .iter()
                .map(|p| [0, 1, 2].map(|k| (f64::from(p[k]) + delta[k]) as f32))
                .collect(),
        )
    }
}

fn bbox_diagonal(points: &[[f32; 3]]) -> f64 {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(f64::from(p[k]));
            hi[k] = hi[k].max(f64::from(p[k]));
        }
    }
    (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt()
}

fn psnr_db(peak: f64, rms: f64) -> f64 {
    20.0 * (peak / rms).log10()
}

/// Evaluates the cut at each of `levels` (`None` = all leaves) against `cloud`, the input the
/// archive was built from. `phase` is told what is being done, for progress display.
pub fn evaluate(
    archive: &Archive,
    cloud: &PointCloud,
    levels: &[Option<u32>],
    phase: &(dyn Fn(&str) + Sync),
) -> Result<Vec<EvalReport>, EvalError> {
    let cuts: Vec<CutSpec> = levels.iter().map(|&l| CutSpec::Level(l)).collect();
    evaluate_cuts(archive, cloud, &cuts, phase)
}

/// σ_p of every node, decoded in parallel (what a greedy cut ranks by).
fn node_sigmas(archive: &Archive, decoder: &SpDecoder) -> Result<Vec<[f32; 3]>, EvalError> {
    (0..archive.node_count())
        .into_par_iter()
        .map(|i| {
            decoder
                .decode(archive.record(i))
                .map(|n| n.sigma_p.to_array())
                .map_err(|source| EvalError::Decode {
                    path: archive.path().display().to_string(),
                    index: i,
                    source,
                })
        })
        .collect()
}

/// [`evaluate`] for any mix of level and bit-budget cuts.
pub fn evaluate_cuts(
    archive: &Archive,
    cloud: &PointCloud,
    cuts: &[CutSpec],
    phase: &(dyn Fn(&str) + Sync),
) -> Result<Vec<EvalReport>, EvalError> {
    evaluate_cuts_with(archive, cloud, cuts, Pca::Separate, phase)
}

/// [`evaluate_cuts`] with the cut nodes generating as `pca` says.
pub fn evaluate_cuts_with(
    archive: &Archive,
    cloud: &PointCloud,
    cuts: &[CutSpec],
    pca: Pca,
    phase: &(dyn Fn(&str) + Sync),
) -> Result<Vec<EvalReport>, EvalError> {
    if archive.kind() == crate::archive::ArchiveKind::Differential {
        return Err(EvalError::Differential {
            path: archive.path().display().to_string(),
        });
    }
    if cloud.positions.is_empty() {
        return Err(EvalError::EmptyInput);
    }
    phase("reading point map");
    let point_map = archive.read_point_map()?;
    let pca = match (pca, archive.unified()) {
        (Pca::AsBuilt, None) => Pca::Separate,
        (pca, _) => pca,
    };
    if pca == Pca::Unified && point_map.is_none() {
        return Err(EvalError::UnifiedNeedsPointMap {
            path: archive.path().display().to_string(),
        });
    }
    if point_map.is_some() && cloud.positions.len() as u64 != archive.input_points() {
        return Err(EvalError::InputMismatch {
            input: cloud.positions.len(),
            archive: archive.input_points(),
        });
    }
    phase("indexing input");
    let positions = reference_positions(archive, cloud);
    let peak = bbox_diagonal(&positions);
    let whole = PointIndex::new(&positions);
    let starts = archive.point_starts();
    let decoder = SpDecoder::new(archive.codec());
    let mut sigmas = None;
    let mut reports = Vec::with_capacity(cuts.len());
    for spec in cuts {
        let (cut, selection) = match *spec {
            CutSpec::Level(level) => {
                let level = level
                    .unwrap_or(archive.max_depth())
                    .min(archive.max_depth());
                (cut_at_level(archive, level), "level")
            }
            CutSpec::Bits {
                bits_per_vertex,
                priority,
            } => {
                if sigmas.is_none() {
                    sigmas = Some(node_sigmas(archive, &decoder)?);
                }
                let sigma = sigmas.as_deref().unwrap_or(&[]);
                let bits_per_node = (archive.record_len() * 8) as f64;
                let max_nodes = (bits_per_vertex * archive.input_points() as f64 / bits_per_node)
                    .floor()
                    .max(1.0) as usize;
                let name = match priority {
                    SplitPriority::Thickness => "greedy-thickness",
                    SplitPriority::Size => "greedy-size",
                };
                (greedy_cut(archive, sigma, max_nodes, priority), name)
            }
        };
        let level = cut.iter().map(|&i| archive.depth(i)).max().unwrap_or(0);
        phase(&format!(
            "{selection} cut, {} nodes: generating and matching",
            cut.len()
        ));
        let ctx = CutContext {
            archive,
            decoder: &decoder,
            positions: &positions,
            normals: &cloud.normals,
            colors: cloud
                .colors
                .as_deref()
                .filter(|_| archive.codec().has_color),
            pca,
            whole: &whole,
            point_map: point_map.as_deref(),
            starts: &starts,
        };
        let (sums, generated) = ctx.measure(&cut)?;
        phase(&format!("{selection} cut: reverse distances"));
        let generated_index = PointIndex::new(&generated);
        let reverse = generated_index.sum_nearest_dist2(&positions);
        let n_generated = generated.len().max(1) as f64;
        let rms = (sums.thesis / n_generated).sqrt();
        let rms_plane = (sums.plane / n_generated).sqrt();
        let rms_reverse = (reverse / positions.len() as f64).sqrt();
        reports.push(EvalReport {
            level,
            nodes_in_cut: cut.len(),
            generated_points: generated.len() as u64,
            rms,
            psnr_db: psnr_db(peak, rms),
            rms_plane,
            psnr_plane_db: psnr_db(peak, rms_plane),
            rms_reverse,
            psnr_reverse_db: psnr_db(peak, rms_reverse),
            normal_error_deg: (sums.normals > 0).then(|| sums.normal_deg / sums.normals as f64),
            color_psnr_db: (sums.colors > 0)
                .then(|| psnr_db(1.0, (sums.color2 / (3 * sums.colors) as f64).sqrt())),
            pca,
            bits_per_vertex: (cut.len() * archive.record_len() * 8) as f64
                / archive.input_points().max(1) as f64,
            codebook_bytes: archive.codebook_bytes(),
            peak,
            matching: if point_map.is_some() {
                Matching::NodePoints
            } else {
                Matching::WholeModel
            },
            selection,
        });
    }
    Ok(reports)
}
