//! A built [`DpSet`] as the parts of a differential `.cas` archive (see `crate::archive`):
//! the tree's topology, leaf DPs per node as point counts, every node's record in one
//! colour-grouped block, the DP codec parameters and the build summary.

use cas_protocol::dp::{DpEncoder, encode_block};
use cas_protocol::quant::ModelKind;
use cas_protocol::{Codebooks, ModelCodec};

use super::{DpError, DpSet};
use crate::archive::{ArchiveParts, DpBuildSummary};

/// The archive contents of `set`, built with tolerance `epsilon`; `up` as the input implies.
pub fn archive_parts(
    set: &DpSet,
    epsilon: f32,
    up: Option<cas_protocol::msg::UpAxisHint>,
) -> Result<ArchiveParts, DpError> {
    let tree = &set.tree;
    let encoder = DpEncoder::new(&set.quant, &set.codec)?;
    let records = encode_block(&encoder, &tree.nodes, tree.colors.as_deref())?;
    let codec = ModelCodec {
        kind: ModelKind::Differential,
        quant: set.quant,
        codebooks: Codebooks::default(),
        has_color: tree.colors.is_some(),
        dp: Some(set.codec),
    };
    let stats = &set.stats;
    let count = |n: usize| n as u64;
    Ok(ArchiveParts {
        codec,
        input_points: tree.leaf_count.first().copied().map_or(0, u64::from),
        leaf_size: 1,
        first_child: tree.first_child.clone(),
        point_count: tree.leaf_count.clone(),
        records,
        record_len: 0,
        point_map: None,
        unified: None,
        up,
        dp_build: Some(DpBuildSummary {
            sampled: count(stats.sampled),
            simplified: count(stats.simplified),
            umbilics: count(stats.umbilics),
            enlarged: count(stats.enlarged),
            flipped_patches: count(stats.flipped_patches),
            skipped_vertices: count(stats.skipped_vertices),
            degenerate_faces: count(stats.degenerate_faces),
            epsilon,
            delta: stats.delta,
            sampling_s: stats.sampling_s,
            simplify_s: stats.simplify_s,
            tree_s: stats.tree_s,
        }),
    })
}
