//! The parts of a differential archive that statistical ones lack: the DP codec parameters
//! (section 6), the build summary `inspect` reports (section 7), and the check that the node
//! records section is one well-formed colour-grouped block with exactly one record per node.
//! Decoding that block is also how a reader gets each record's offset, so offsets are not stored.

use cas_protocol::ModelCodec;
use cas_protocol::dp::{
    DP_CODEC_PARAMS_BYTES, DpCodecParams, DpDecoder, DpNode, decode_block, record_len,
};

use super::layout::ByteReader;

/// Counts and timings of the DP build, kept for `inspect` (Table 6.1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DpBuildSummary {
    /// DPs sampled before simplification.
    pub sampled: u64,
    /// DPs kept (the tree's leaves).
    pub simplified: u64,
    pub umbilics: u64,
    /// Rectangles enlarged by the undersampling fix (§3.1.2).
    pub enlarged: u64,
    pub flipped_patches: u64,
    pub skipped_vertices: u64,
    pub degenerate_faces: u64,
    pub epsilon: f32,
    /// δ in model units.
    pub delta: f32,
    pub sampling_s: f64,
    pub simplify_s: f64,
    pub tree_s: f64,
}

/// Bytes of the build-summary section: 7 × u64, 2 × f32, 3 × f64.
pub const DP_BUILD_SUMMARY_BYTES: usize = 7 * 8 + 2 * 4 + 3 * 8;

impl DpBuildSummary {
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(DP_BUILD_SUMMARY_BYTES);
        for v in [
            self.sampled,
            self.simplified,
            self.umbilics,
            self.enlarged,
            self.flipped_patches,
            self.skipped_vertices,
            self.degenerate_faces,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.epsilon.to_le_bytes());
        out.extend_from_slice(&self.delta.to_le_bytes());
        for v in [self.sampling_s, self.simplify_s, self.tree_s] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        if bytes.len() != DP_BUILD_SUMMARY_BYTES {
            return Err(format!(
                "{} bytes, expected {DP_BUILD_SUMMARY_BYTES}",
                bytes.len()
            ));
        }
        let mut r = ByteReader::new(bytes);
        let mut u = [0u64; 7];
        for v in &mut u {
            *v = r.u64().unwrap_or(0);
        }
        let (epsilon, delta) = (r.f32().unwrap_or(0.0), r.f32().unwrap_or(0.0));
        let mut t = [0f64; 3];
        for v in &mut t {
            *v = r.f64().unwrap_or(0.0);
        }
        Ok(Self {
            sampled: u[0],
            simplified: u[1],
            umbilics: u[2],
            enlarged: u[3],
            flipped_patches: u[4],
            skipped_vertices: u[5],
            degenerate_faces: u[6],
            epsilon,
            delta,
            sampling_s: t[0],
            simplify_s: t[1],
            tree_s: t[2],
        })
    }
}

/// The decoded node records of a differential archive.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DpContents {
    /// One DP per node, breadth-first.
    pub nodes: Vec<DpNode>,
    /// One colour per node when the model has colour.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Start of each node's record in the records block.
    pub record_offsets: Vec<u32>,
    /// Length of each node's record (14 or 15 bytes).
    pub record_lens: Vec<u8>,
    pub build: Option<DpBuildSummary>,
}

/// Parses section 6.
pub fn codec_params_from_bytes(bytes: &[u8]) -> Result<DpCodecParams, String> {
    if bytes.len() != DP_CODEC_PARAMS_BYTES {
        return Err(format!(
            "{} bytes, expected {DP_CODEC_PARAMS_BYTES}",
            bytes.len()
        ));
    }
    DpCodecParams::from_bytes(bytes).map_err(|e| e.to_string())
}

/// Decodes and checks the records block against the node count; the error names the fault.
pub fn decode_records(
    codec: &ModelCodec,
    block: &[u8],
    nodes: usize,
) -> Result<DpContents, String> {
    let params = codec
        .dp
        .as_ref()
        .ok_or("a differential model needs DP codec parameters")?;
    let decoder = DpDecoder::new(&codec.quant, params).map_err(|e| e.to_string())?;
    let decoded = decode_block(&decoder, block, codec.has_color).map_err(|e| e.to_string())?;
    if decoded.nodes.len() != nodes {
        return Err(format!("{} records for {nodes} nodes", decoded.nodes.len()));
    }
    let record_lens = decoded
        .record_offsets
        .iter()
        .map(|&o| {
            block
                .get(o as usize..)
                .ok_or_else(|| "record offset outside the block".to_string())
                .and_then(|rest| record_len(rest).map_err(|e| e.to_string()))
                .map(|len| len as u8)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(DpContents {
        nodes: decoded.nodes,
        colors: decoded.colors,
        record_offsets: decoded.record_offsets,
        record_lens,
        build: None,
    })
}
