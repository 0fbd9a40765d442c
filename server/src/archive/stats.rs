//! Figures that describe an archive (what `cas-server inspect` prints), including the balance
//! measures of the thesis's Table 6.3: APR, the mean over internal nodes of the ratio of the
//! larger to the smaller child point count, and σAPR, the same ratio for the children's largest
//! position deviation σ_p¹ (decoded from the records, so it is what a client sees).

use cas_protocol::sp::SpDecoder;
use cas_protocol::sp::codec::CodecError;
use rayon::prelude::*;
use serde::Serialize;

use super::{Archive, section};

/// Bytes of one named section.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SectionSize {
    pub name: &'static str,
    pub bytes: u64,
}

/// Everything `inspect` reports. The first nine field names are the CLI's JSON contract.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ArchiveStats {
    pub input_points: u64,
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: u32,
    pub bytes_per_node: usize,
    pub apr: f64,
    pub sigma_apr: f64,
    pub archive_bytes: u64,
    /// Archive bytes without the point map × 8 / input points.
    pub bits_per_input_point: f64,
    /// Node record bytes only × 8 / input points.
    pub node_bits_per_input_point: f64,
    pub node_bytes: u64,
    pub point_map_bytes: u64,
    pub has_point_map: bool,
    pub has_color: bool,
    pub leaf_size: u32,
    pub codebook_sigma_p: usize,
    pub codebook_sigma_n: usize,
    pub codebook_sigma_c: usize,
    pub codebook_bytes: u64,
    /// Nodes stored unified (`build --pca`); 0 for a separate archive.
    pub unified_nodes: usize,
    pub sections: Vec<SectionSize>,
    /// Differential archives only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dp: Option<DpStatsReport>,
}

/// What `inspect` adds for a differential archive (Table 6.1 figures).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DpStatsReport {
    /// DPs sampled before simplification (from the build summary; 0 when absent).
    pub sampled: u64,
    /// DPs kept: the tree's leaves.
    pub simplified: u64,
    /// Mean record bytes per node, colour group headers included.
    pub bytes_per_dp: f64,
    /// Leaves whose rectangle is written explicitly (2 extra bytes) rather than derived
    /// from the curvatures (1 zero byte).
    pub explicit_rectangles: u64,
    pub epsilon: f32,
    pub delta: f32,
    pub umbilics: u64,
    pub enlarged: u64,
    pub sampling_s: f64,
    pub simplify_s: f64,
    pub tree_s: f64,
}

/// A decode failure while computing σAPR.
#[derive(Debug, thiserror::Error)]
#[error("{path}: node {index}: {source}")]
pub struct StatsError {
    pub path: String,
    pub index: usize,
    pub source: CodecError,
}

/// Mean of max/min over the children pairs of every internal node, `value` giving each node's
/// measure; pairs whose smaller value is not positive are skipped. 1.0 for a single node.
pub fn partition_ratio(first_child: &[u32], value: impl Fn(usize) -> f64) -> f64 {
    let (sum, pairs) = first_child
        .iter()
        .filter(|&&fc| fc != 0)
        .filter_map(|&fc| {
            let (a, b) = (value(fc as usize), value(fc as usize + 1));
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            (lo > 0.0 && hi.is_finite()).then(|| hi / lo)
        })
        .fold((0.0, 0usize), |(s, n), r| (s + r, n + 1));
    if pairs == 0 { 1.0 } else { sum / pairs as f64 }
}

impl ArchiveStats {
    /// Computes the figures; decodes every node once (in parallel) for σAPR.
    pub fn compute(archive: &Archive) -> Result<Self, StatsError> {
        if let Some(dp) = archive.dp() {
            // The DP analogue of σ_p¹: the half diagonal of each node's rectangle.
            let size: Vec<f32> = dp
                .nodes
                .iter()
                .map(|n| n.half_extent[0].hypot(n.half_extent[1]))
                .collect();
            let build = dp.build.unwrap_or_default();
            let nodes = archive.node_count().max(1) as f64;
            let report = DpStatsReport {
                sampled: build.sampled,
                simplified: archive.leaf_count() as u64,
                bytes_per_dp: archive.records().len() as f64 / nodes,
                explicit_rectangles: dp.record_lens.iter().filter(|&&l| l > 14).count() as u64,
                epsilon: build.epsilon,
                delta: build.delta,
                umbilics: build.umbilics,
                enlarged: build.enlarged,
                sampling_s: build.sampling_s,
                simplify_s: build.simplify_s,
                tree_s: build.tree_s,
            };
            return Ok(Self::assemble(archive, size, Some(report)));
        }
        let decoder = SpDecoder::new(archive.codec());
        let sigma1: Vec<f32> = (0..archive.node_count())
            .into_par_iter()
            .map(|i| {
                decoder
                    .decode(archive.record(i))
                    .map(|n| n.sigma_p.x)
                    .map_err(|source| StatsError {
                        path: archive.path().display().to_string(),
                        index: i,
                        source,
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self::assemble(archive, sigma1, None))
    }

    /// The figures common to both kinds; `sigma1` is each node's size measure for σAPR.
    fn assemble(archive: &Archive, sigma1: Vec<f32>, dp: Option<DpStatsReport>) -> Self {
        let first_child = archive.first_child_array();
        let counts = archive.point_counts();
        let apr = partition_ratio(first_child, |i| f64::from(counts[i]));
        let sigma_apr = partition_ratio(first_child, |i| f64::from(sigma1[i]));
        let input_points = archive.input_points().max(1) as f64;
        let node_bytes = archive.records().len() as u64;
        let point_map_bytes = archive.point_map_bytes();
        let books = &archive.codec().codebooks;
        let sections = archive
            .sections()
            .iter()
            .map(|e| SectionSize {
                name: section::name(e.id),
                bytes: e.length,
            })
            .collect();
        Self {
            input_points: archive.input_points(),
            nodes: archive.node_count(),
            leaves: archive.leaf_count(),
            max_depth: archive.max_depth(),
            bytes_per_node: archive.record_len(),
            apr,
            sigma_apr,
            archive_bytes: archive.file_bytes(),
            bits_per_input_point: (archive.file_bytes() - point_map_bytes) as f64 * 8.0
                / input_points,
            node_bits_per_input_point: node_bytes as f64 * 8.0 / input_points,
            node_bytes,
            point_map_bytes,
            has_point_map: archive.has_point_map(),
            has_color: archive.codec().has_color,
            leaf_size: archive.header().leaf_size,
            codebook_sigma_p: books.sigma_p.len(),
            codebook_sigma_n: books.sigma_n.len(),
            codebook_sigma_c: books.sigma_c.len(),
            codebook_bytes: archive.codebook_bytes(),
            unified_nodes: archive.unified().map_or(0, |u| u.len()),
            sections,
            dp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::partition_ratio;

    #[test]
    fn ratio_of_children() {
        // 0 → (1, 2), 1 → (3, 4): ratios 6/4 and 3/3.
        let first_child = [1, 3, 0, 0, 0];
        let counts = [10.0, 6.0, 4.0, 3.0, 3.0];
        assert!((partition_ratio(&first_child, |i| counts[i]) - 1.25).abs() < 1e-12);
        assert_eq!(partition_ratio(&[0], |_| 1.0), 1.0);
    }
}
