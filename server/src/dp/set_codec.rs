//! A whole DP set as bytes: a small self-describing header, the tree's shape as a leaf bitmask
//! and the node records in breadth-first order as one colour-grouped block
//! (`cas_protocol::dp::group`). Bounds and normal cones are derived data and are recomputed on
//! decode ([`super::tree::compute_bounds`]).
//!
//! ```text
//! magic        8 B   "CASDPSET"
//! version      u32   1
//! nodes        u32
//! has colour   u32   0 / 1
//! offset       3 × f64
//! bbox         min 3 × f32, max 3 × f32
//! codec        24 B  DpCodecParams::to_bytes
//! leaf bits    ⌈nodes / 8⌉ B, bit i (LSB first) set when node i is a leaf
//! block        the rest: groups of records (see cas_protocol::dp::group)
//! ```
//!
//! The tree is full and breadth-first, so the bitmask is its whole topology: the k-th internal
//! node (in index order) has first child 2k + 1.

use cas_protocol::QuantParams;
use cas_protocol::dp::{DpCodecParams, DpDecoder, DpEncoder, decode_block, encode_block};

use super::error::DpError;
use super::tree::{DpTree, compute_bounds};
use super::{DpSet, DpStats};

const MAGIC: [u8; 8] = *b"CASDPSET";
const VERSION: u32 = 1;
/// Bytes before the leaf bitmask.
const HEADER_BYTES: usize = 8 + 4 * 3 + 8 * 3 + 4 * 6 + cas_protocol::dp::DP_CODEC_PARAMS_BYTES;
/// Bytes of one DP as plain f32 fields (position, û, v̂, λ_u, λ_v, two half extents): the
/// "without encoding" size of Table 6.1.
pub const FLOAT_DP_BYTES: usize = 13 * 4;

/// Encodes the tree of `set` (every node, breadth-first).
pub fn encode_dp_set(set: &DpSet) -> Result<Vec<u8>, DpError> {
    let tree = &set.tree;
    let encoder = DpEncoder::new(&set.quant, &set.codec)?;
    let block = encode_block(&encoder, &tree.nodes, tree.colors.as_deref())?;
    let n = tree.nodes.len();
    let mut out = Vec::with_capacity(HEADER_BYTES + n.div_ceil(8) + block.len());
    out.extend_from_slice(&MAGIC);
    let node_count =
        u32::try_from(n).map_err(|_| DpError::Malformed("more than 2³² nodes".into()))?;
    for v in [VERSION, node_count, u32::from(tree.colors.is_some())] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in set.quant.offset {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in set.quant.bbox_min.iter().chain(&set.quant.bbox_max) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&set.codec.to_bytes());
    let mut bits = vec![0u8; n.div_ceil(8)];
    for i in 0..n {
        if tree.first_child[i] == 0 {
            bits[i / 8] |= 1 << (i % 8);
        }
    }
    out.extend_from_slice(&bits);
    out.extend_from_slice(&block);
    Ok(out)
}

/// A decoded DP set and where each node's record lies, so a server can forward record bytes.
#[derive(Clone, Debug)]
pub struct DecodedDpSet {
    pub set: DpSet,
    /// Offset of the record block in the input bytes.
    pub block_start: usize,
    /// Offset of node i's record within the block.
    pub record_offsets: Vec<u32>,
}

/// Decodes [`encode_dp_set`] output; any inconsistency is [`DpError::Malformed`].
pub fn decode_dp_set(bytes: &[u8]) -> Result<DecodedDpSet, DpError> {
    let bad = |m: &str| DpError::Malformed(m.to_string());
    if bytes.len() < HEADER_BYTES || bytes[..8] != MAGIC {
        return Err(bad("not a DP set (magic or length)"));
    }
    let mut pos = 8;
    let mut take = |len: usize| {
        let slice = &bytes[pos..pos + len];
        pos += len;
        slice
    };
    let u32_of = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let (version, node_count, has_color) =
        (u32_of(take(4)), u32_of(take(4)) as usize, u32_of(take(4)));
    if version != VERSION {
        return Err(DpError::Malformed(format!(
            "version {version}, this build reads {VERSION}"
        )));
    }
    let has_color = match has_color {
        0 => false,
        1 => true,
        _ => return Err(bad("colour flag is not 0 or 1")),
    };
    let mut offset = [0f64; 3];
    for v in &mut offset {
        let b = take(8);
        *v = f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
    }
    let mut bbox = [0f32; 6];
    for v in &mut bbox {
        *v = f32::from_le_bytes(take(4).try_into().map_err(|_| bad("bbox"))?);
    }
    let codec = DpCodecParams::from_bytes(take(cas_protocol::dp::DP_CODEC_PARAMS_BYTES))?;
    if offset.iter().any(|v| !v.is_finite()) {
        return Err(bad("offset is not finite"));
    }
    let quant = QuantParams {
        offset,
        bbox_min: [bbox[0], bbox[1], bbox[2]],
        bbox_max: [bbox[3], bbox[4], bbox[5]],
    };
    let bits = bytes
        .get(pos..pos + node_count.div_ceil(8))
        .ok_or_else(|| bad("leaf bitmask cut short"))?;
    let block_start = pos + bits.len();
    let first_child = topology(bits, node_count)?;
    let decoder = DpDecoder::new(&quant, &codec)?;
    let block = decode_block(&decoder, &bytes[block_start..], has_color)?;
    if block.nodes.len() != node_count {
        return Err(DpError::Malformed(format!(
            "{} records for {node_count} nodes",
            block.nodes.len()
        )));
    }
    let mut parent = vec![u32::MAX; node_count];
    for (i, &c) in first_child.iter().enumerate() {
        if c != 0 {
            parent[c as usize] = i as u32;
            parent[c as usize + 1] = i as u32;
        }
    }
    let mut tree = DpTree {
        nodes: block.nodes,
        colors: block.colors,
        first_child,
        parent,
        ..DpTree::default()
    };
    compute_bounds(&mut tree);
    let stats = DpStats {
        simplified: tree.leaf_count.first().copied().unwrap_or(0) as usize,
        ..DpStats::default()
    };
    let set = DpSet {
        quant,
        codec,
        tree,
        stats,
    };
    Ok(DecodedDpSet {
        set,
        block_start,
        record_offsets: block.record_offsets,
    })
}

/// First children from the leaf bitmask, checking the tree is full and breadth-first.
fn topology(bits: &[u8], node_count: usize) -> Result<Vec<u32>, DpError> {
    let is_leaf = |i: usize| bits[i / 8] & (1 << (i % 8)) != 0;
    let mut first_child = vec![0u32; node_count];
    let mut internal = 0usize;
    for (i, slot) in first_child.iter_mut().enumerate() {
        if !is_leaf(i) {
            let child = 2 * internal + 1;
            if child + 1 >= node_count || child <= i {
                return Err(DpError::Malformed(format!(
                    "internal node {i} has children past the {node_count} nodes"
                )));
            }
            *slot = child as u32;
            internal += 1;
        }
    }
    if node_count > 0 && 2 * internal + 1 != node_count {
        return Err(DpError::Malformed(format!(
            "{internal} internal nodes cannot have {node_count} nodes in a full tree"
        )));
    }
    Ok(first_child)
}
