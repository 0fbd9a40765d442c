//! A model as the streaming server holds it: one per archive, built once and shared by every
//! session through an `Arc`. Besides the encoded records it keeps the tree's O(1) lookups
//! (breadth-first indices with adjacent siblings, parent array, heap ids) and each node's
//! culling data decoded once into compact f32 [`NodeBounds`], so refining a cut never decodes
//! a record.

use cas_protocol::msg::{ModelInfo, ModelSummary};
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::{CodecError, SpDecoder};
use cas_protocol::view::NodeBounds;
use cas_protocol::{ModelCodec, NodeId};
use thiserror::Error;

use crate::archive::{Archive, topology};

#[path = "dp_model.rs"]
mod dp_model;

/// Why a model cannot be served.
#[derive(Debug, Error, PartialEq)]
pub enum ModelError {
    #[error("model {model}: a differential model is served from its archive (Model::from_archive)")]
    NotStatistical { model: String },
    #[error("model {model}: differential records: {message}")]
    DpRecords { model: String, message: String },
    #[error("model {model}: {message}")]
    Topology { model: String, message: String },
    #[error("model {model}: {got} record bytes for {nodes} nodes of {record_len} bytes")]
    RecordBytes {
        model: String,
        got: usize,
        nodes: usize,
        record_len: usize,
    },
    #[error("model {model}: {count} culling entries for {nodes} nodes")]
    BoundsCount {
        model: String,
        count: usize,
        nodes: usize,
    },
    #[error("model {model}: node {index}: {source}")]
    Record {
        model: String,
        index: usize,
        source: CodecError,
    },
}

/// The bytes a Root or Split op carries, per node.
#[derive(Debug)]
enum Payloads {
    /// Statistical: fixed-length records, node after node, so siblings' records are adjacent.
    Fixed { records: Vec<u8>, record_len: usize },
    /// Differential: one colour-grouped block per op, prepared once: entry 0 holds the root
    /// alone, the entry of a first child holds that child and its sibling; bytes
    /// `start[i]..start[i + 1]`, empty for the other nodes.
    Blocks { bytes: Vec<u8>, start: Vec<u32> },
}

/// Culling data above this size is asked for ahead of the pass: a few times the per-core L2
/// of current servers (1–2 MiB).
const PREFETCH_ABOVE_BYTES: usize = 8 << 20;

/// One streamable model. Node indices are breadth-first positions (root 0).
#[derive(Debug)]
pub struct ServedModel {
    name: String,
    codec: ModelCodec,
    payloads: Payloads,
    /// 0 for a leaf; children are `first_child[i]` and `first_child[i] + 1`.
    first_child: Vec<u32>,
    /// `u32::MAX` for the root.
    parent: Vec<u32>,
    /// Heap ids, strictly increasing with the index.
    node_ids: Vec<NodeId>,
    bounds: Vec<NodeBounds>,
    max_depth: u32,
    input_points: u64,
    up: Option<cas_protocol::msg::UpAxisHint>,
}

impl ServedModel {
    /// Builds the served form of an opened (already checked) archive.
    pub fn from_archive(name: &str, archive: &Archive) -> Result<Self, ModelError> {
        let model = match archive.dp() {
            Some(dp) => dp_model::from_dp_archive(name, archive, dp),
            None => Self::from_parts(
                name,
                archive.codec().clone(),
                archive.first_child_array().to_vec(),
                archive.records().to_vec(),
                archive.input_points(),
            ),
        }?;
        Ok(ServedModel {
            up: archive.up_hint(),
            ..model
        })
    }

    /// Builds a model from its parts, decoding every record once for the culling data.
    /// `first_child` follows the archive's rules (breadth-first, siblings adjacent).
    pub fn from_parts(
        name: &str,
        codec: ModelCodec,
        first_child: Vec<u32>,
        records: Vec<u8>,
        input_points: u64,
    ) -> Result<Self, ModelError> {
        if codec.kind != ModelKind::Statistical {
            return Err(ModelError::NotStatistical {
                model: name.to_owned(),
            });
        }
        let decoder = SpDecoder::new(&codec);
        let record_len = decoder.record_len();
        check_record_bytes(name, &records, first_child.len(), record_len)?;
        let bounds = records
            .chunks_exact(record_len)
            .enumerate()
            .map(|(index, record)| {
                decoder
                    .decode_bounds(record)
                    .map_err(|source| ModelError::Record {
                        model: name.to_owned(),
                        index,
                        source,
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::from_decoded(name, codec, first_child, records, bounds, input_points)
    }

    /// Builds a model whose culling data is given rather than decoded from `records` (for
    /// synthetic trees in tests and benchmarks; the records are streamed as they are).
    pub fn from_decoded(
        name: &str,
        codec: ModelCodec,
        first_child: Vec<u32>,
        records: Vec<u8>,
        bounds: Vec<NodeBounds>,
        input_points: u64,
    ) -> Result<Self, ModelError> {
        if codec.kind != ModelKind::Statistical {
            return Err(ModelError::NotStatistical {
                model: name.to_owned(),
            });
        }
        let record_len = SpDecoder::new(&codec).record_len();
        let nodes = first_child.len();
        check_record_bytes(name, &records, nodes, record_len)?;
        Self::assemble(
            name,
            codec,
            first_child,
            Payloads::Fixed {
                records,
                record_len,
            },
            bounds,
            input_points,
        )
    }

    /// The shared tail of every constructor: topology checks and lookups.
    fn assemble(
        name: &str,
        codec: ModelCodec,
        first_child: Vec<u32>,
        payloads: Payloads,
        bounds: Vec<NodeBounds>,
        input_points: u64,
    ) -> Result<Self, ModelError> {
        let nodes = first_child.len();
        if bounds.len() != nodes {
            return Err(ModelError::BoundsCount {
                model: name.to_owned(),
                count: bounds.len(),
                nodes,
            });
        }
        let topo = topology::derive(&first_child).map_err(|e| ModelError::Topology {
            model: name.to_owned(),
            message: e.message,
        })?;
        Ok(ServedModel {
            name: name.to_owned(),
            codec,
            payloads,
            first_child,
            parent: topo.parent,
            node_ids: topo.node_ids,
            bounds,
            max_depth: topo.max_depth,
            input_points,
            up: None,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn codec(&self) -> &ModelCodec {
        &self.codec
    }

    /// The startup phase sent on OpenModel (§5.2.1).
    pub fn info(&self) -> ModelInfo {
        ModelInfo {
            name: self.name.clone(),
            codec: self.codec.clone(),
            nodes: self.node_count() as u64,
            max_depth: self.max_depth,
            input_points: self.input_points,
            up: self.up,
        }
    }

    /// The Welcome list entry.
    pub fn summary(&self) -> ModelSummary {
        ModelSummary {
            name: self.name.clone(),
            kind: self.codec.kind,
            nodes: self.node_count() as u64,
            input_points: self.input_points,
        }
    }

    pub fn node_count(&self) -> usize {
        self.first_child.len()
    }

    pub fn max_depth(&self) -> u32 {
        self.max_depth
    }

    pub fn input_points(&self) -> u64 {
        self.input_points
    }

    /// Bytes of one node record (13, or 17 with colour); 0 for a differential model, whose
    /// records are 14 or 15 bytes and grouped by colour.
    pub fn record_len(&self) -> usize {
        match &self.payloads {
            Payloads::Fixed { record_len, .. } => *record_len,
            Payloads::Blocks { .. } => 0,
        }
    }

    /// Payload of a Root op: the root's record (a one-record block for DPs). Empty for a
    /// statistical index outside the tree.
    pub fn record(&self, index: u32) -> &[u8] {
        match &self.payloads {
            Payloads::Fixed {
                records,
                record_len,
            } => {
                let start = index as usize * record_len;
                records.get(start..start + record_len).unwrap_or(&[])
            }
            Payloads::Blocks { .. } if index == 0 => self.block(0),
            Payloads::Blocks { .. } => &[],
        }
    }

    /// Payload of a Split op: the two children's records, adjacent in storage because
    /// siblings are (a two-record block for DPs).
    pub fn sibling_records(&self, first_child: u32) -> &[u8] {
        match &self.payloads {
            Payloads::Fixed {
                records,
                record_len,
            } => {
                let start = first_child as usize * record_len;
                records.get(start..start + 2 * record_len).unwrap_or(&[])
            }
            Payloads::Blocks { .. } => self.block(first_child),
        }
    }

    fn block(&self, index: u32) -> &[u8] {
        let Payloads::Blocks { bytes, start } = &self.payloads else {
            return &[];
        };
        let i = index as usize;
        match (start.get(i), start.get(i + 1)) {
            (Some(&a), Some(&b)) => bytes.get(a as usize..b as usize).unwrap_or(&[]),
            _ => &[],
        }
    }

    /// Index of the first child, `None` for a leaf.
    #[inline]
    pub fn first_child(&self, index: u32) -> Option<u32> {
        match self.first_child.get(index as usize) {
            Some(&fc) if fc != 0 => Some(fc),
            _ => None,
        }
    }

    /// Whether the culling data is too large to stay cached between updates, so that a pass
    /// gains by asking for it ahead ([`super::prefetch`]). A heuristic: measured, the look-ahead
    /// takes autzen-full's 88 MB from 40 to 27 ns per cut node at 3° per update, and costs
    /// lion-takanawa's 2.8 MB (which stays in cache) 30 % more.
    #[inline]
    pub(super) fn culling_outgrows_cache(&self) -> bool {
        self.bounds.len() * size_of::<NodeBounds>() > PREFETCH_ABOVE_BYTES
    }

    /// Asks for the child-array slot of `index` ahead of a `first_child` call (a split
    /// candidate's, read once the pass is over).
    #[inline]
    pub(super) fn prefetch_first_child(&self, index: u32) {
        if let Some(slot) = self.first_child.get(index as usize) {
            super::prefetch::prefetch(slot);
        }
    }

    /// Asks for what splitting a node with first child `fc` reads: the children's culling
    /// data, child slots and records.
    #[inline]
    pub(super) fn prefetch_children(&self, fc: u32) {
        use super::prefetch::prefetch;
        let i = fc as usize;
        if let Some(pair) = self.bounds.get(i..i + 2) {
            prefetch(&pair[0]);
            prefetch(&pair[1]);
        }
        if let Some(slot) = self.first_child.get(i) {
            prefetch(slot);
        }
        if let Some(first) = self.sibling_records(fc).first() {
            prefetch(first);
        }
    }

    /// Index of the parent, `None` for the root.
    #[inline]
    pub fn parent(&self, index: u32) -> Option<u32> {
        match self.parent.get(index as usize) {
            Some(&p) if p != u32::MAX => Some(p),
            _ => None,
        }
    }

    #[inline]
    pub fn node_id(&self, index: u32) -> NodeId {
        self.node_ids
            .get(index as usize)
            .copied()
            .unwrap_or(NodeId(0))
    }

    /// Index of heap id `id` (binary search: ids grow with the breadth-first index).
    pub fn index_of(&self, id: NodeId) -> Option<u32> {
        self.node_ids.binary_search(&id).ok().map(|i| i as u32)
    }

    /// Culling data of node `index`.
    #[inline]
    pub fn bounds(&self, index: u32) -> &NodeBounds {
        // Indices come from this model's own lookups; the root stands in for a bad one.
        self.bounds.get(index as usize).unwrap_or(&self.bounds[0])
    }

    /// Heap bytes held (shared by every session serving this model).
    pub fn memory_bytes(&self) -> usize {
        let payloads = match &self.payloads {
            Payloads::Fixed { records, .. } => records.capacity(),
            Payloads::Blocks { bytes, start } => bytes.capacity() + start.capacity() * 4,
        };
        payloads
            + self.first_child.capacity() * 4
            + self.parent.capacity() * 4
            + self.node_ids.capacity() * size_of::<NodeId>()
            + self.bounds.capacity() * size_of::<NodeBounds>()
    }
}

fn check_record_bytes(
    name: &str,
    records: &[u8],
    nodes: usize,
    record_len: usize,
) -> Result<(), ModelError> {
    if Some(records.len()) != nodes.checked_mul(record_len) {
        return Err(ModelError::RecordBytes {
            model: name.to_owned(),
            got: records.len(),
            nodes,
            record_len,
        });
    }
    Ok(())
}
