//! The client's side of a streaming session (thesis §5.2.1–5.2.3): it holds the model's codec
//! (the startup phase), the held set — the cut and every ancestor of it, so a merge needs no
//! payload unless the ancestor's record was elided — and applies each Update's splits and merges, checking the cut's length and digest
//! against the server's mirror after every update. It answers what to draw: the cut's visible
//! nodes, decoded, with the number of points each generates, by the same view functions the
//! server refines with. No I/O and no runtime: it compiles for wasm32.
//!
//! Every op is checked before it changes anything, so whatever a hostile or buggy server sends,
//! the local cut stays a valid cut of the tree; after an error a client may Resume with it.

mod apply;
mod held;
mod payload;
mod shadows;
mod shared_decoder;

use std::sync::Arc;

use cas_protocol::dp::{DpCodecError, DpNode};
use cas_protocol::msg::{Camera, ClientMsg, ModelInfo};
use cas_protocol::sp::{CodecError, SpDecoder};
use cas_protocol::view::ViewGeometry;
use cas_protocol::{NodeId, SpNode};
use thiserror::Error;

use held::HeldSet;
pub use payload::DP_SLOT_BYTES;
use payload::NodeCodec;
pub use shadows::ShadowApplyError;

/// Why an Update was refused. The ops before the offending one have been applied.
#[derive(Debug, Error, PartialEq)]
pub enum SessionError {
    #[error("update {seq}: op {op}: node {node:?} is not held")]
    UnknownNode { seq: u64, op: usize, node: NodeId },
    #[error("update {seq}: op {op}: node id {node:?} is invalid or deeper than the model")]
    BadNodeId { seq: u64, op: usize, node: NodeId },
    #[error("update {seq}: op {op}: split of {node:?}, which is not in the cut")]
    SplitNotInCut { seq: u64, op: usize, node: NodeId },
    #[error("update {seq}: op {op}: merge into {node:?}, whose children are not both in the cut")]
    MergeChildrenNotInCut { seq: u64, op: usize, node: NodeId },
    #[error("update {seq}: op {op}: {node:?} is already held")]
    AlreadyHeld { seq: u64, op: usize, node: NodeId },
    #[error("update {seq}: op {op}: {got} payload bytes, expected {expected}")]
    WrongRecordLength {
        seq: u64,
        op: usize,
        expected: usize,
        got: usize,
    },
    #[error("update {seq}: op {op}: undecodable record: {source}")]
    BadRecord {
        seq: u64,
        op: usize,
        source: CodecError,
    },
    #[error("update {seq}: op {op}: bad differential point block: {source}")]
    BadDpPayload {
        seq: u64,
        op: usize,
        source: DpCodecError,
    },
    #[error("update {seq}: op {op}: payload holds {got} nodes, expected {expected}")]
    WrongNodeCount {
        seq: u64,
        op: usize,
        expected: usize,
        got: usize,
    },
    #[error("update {seq}: the model's codec cannot decode nodes: {message}")]
    UnusableCodec { seq: u64, message: String },
    #[error("update {seq}: op {op}: a split or merge before the session has a root")]
    NoRoot { seq: u64, op: usize },
    #[error("update {seq}: the held set would exceed the model's {nodes} nodes")]
    TooManyNodes { seq: u64, nodes: u64 },
    #[error("update {seq}: cut has {local} nodes, the server's has {server}")]
    CutLenMismatch { seq: u64, local: usize, server: u32 },
    #[error("update {seq}: cut digest {local:016x} differs from the server's {server:016x}")]
    DigestMismatch { seq: u64, local: u64, server: u64 },
    #[error("update {seq}: {nodes} nodes whose records were elided are left in the cut")]
    RecordlessInCut { seq: u64, nodes: usize },
}

/// What one Update did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ApplyStats {
    pub ops: usize,
    pub splits: usize,
    pub merges: usize,
    /// Node record bytes received.
    pub payload_bytes: usize,
    pub cut_len: usize,
}

/// A cut node to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisibleNode {
    pub id: NodeId,
    pub node: SpNode,
    /// Table 3.1 count for the node's screen size.
    pub points: u32,
}

/// The drawable part of the cut for one camera.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VisibleSet {
    pub nodes: Vec<VisibleNode>,
    pub points_to_generate: u64,
    /// Cut nodes culled by frustum or back face.
    pub culled: usize,
}

/// A visible differential point of the cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisibleDp {
    pub id: NodeId,
    pub node: DpNode,
    pub color: Option<[u8; 3]>,
}

/// One model's session state on the client.
#[derive(Debug)]
pub struct ClientSession {
    info: ModelInfo,
    decoder: Arc<SpDecoder>,
    codec: NodeCodec,
    record_len: usize,
    held: HeldSet,
    updates: u64,
    shadows: shadows::ShadowState,
}

impl ClientSession {
    /// A session for the model the server described; empty until the first Update's Root.
    /// Statistical and differential models alike; a differential model whose codec cannot
    /// decode makes every Update fail with [`SessionError::UnusableCodec`].
    pub fn new(info: ModelInfo) -> Self {
        let decoder = shared_decoder::sp_decoder(&info.codec);
        let codec = NodeCodec::new(&info.codec, &decoder);
        let record_len = codec.slot_len();
        ClientSession {
            info,
            decoder,
            codec,
            record_len,
            held: HeldSet::new(record_len),
            updates: 0,
            shadows: shadows::ShadowState::default(),
        }
    }

    /// Whether the model holds differential points.
    pub fn is_differential(&self) -> bool {
        self.info.codec.kind == cas_protocol::quant::ModelKind::Differential
    }

    /// The cut's differential points with their colours (empty for a statistical model).
    pub fn cut_dps(&self) -> impl Iterator<Item = VisibleDp> + '_ {
        self.held.cut.iter().filter_map(|c| self.dp_of(c))
    }

    /// The DP of one cut entry (`None` for a statistical model).
    fn dp_of(&self, c: &held::CutNode) -> Option<VisibleDp> {
        let (node, color) = self.codec.slot_dp(self.held.slot_record(c.slot))?;
        Some(VisibleDp {
            id: c.id,
            node,
            color,
        })
    }

    /// The cut's differential points and their colours as the DP renderers take them
    /// (colours `None` for a model without colour).
    pub fn cut_dp_arrays(&self) -> (Vec<DpNode>, Option<Vec<[u8; 3]>>) {
        let (dps, colors): (Vec<_>, Vec<_>) = self.cut_dps().map(|d| (d.node, d.color)).unzip();
        (dps, colors.into_iter().collect())
    }

    /// The cut's differential points that survive frustum and back-face culling.
    pub fn visible_dps(&self, camera: &Camera, viewport_px: [u32; 2]) -> Vec<VisibleDp> {
        let g = ViewGeometry::new(camera, viewport_px);
        self.held
            .cut
            .iter()
            .filter(|c| g.visibility(&c.bounds).is_visible())
            .filter_map(|c| self.dp_of(c))
            .collect()
    }

    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The statistical decoder (meaningless for a differential model: use [`Self::cut_dps`]).
    pub fn decoder(&self) -> &SpDecoder {
        &self.decoder
    }

    /// Bytes of one held slot: the SP record length, or [`DP_SLOT_BYTES`].
    pub fn record_len(&self) -> usize {
        self.record_len
    }

    pub fn cut_len(&self) -> usize {
        self.held.cut.len()
    }

    /// Cut plus ancestors.
    pub fn held_len(&self) -> usize {
        self.held.len()
    }

    /// Wrapping sum of `cut_digest_term` over the local cut.
    pub fn digest(&self) -> u64 {
        self.held.digest
    }

    /// Updates applied so far.
    pub fn updates_applied(&self) -> u64 {
        self.updates
    }

    pub fn is_in_cut(&self, id: NodeId) -> bool {
        self.held.in_cut(id)
    }

    /// The record of any held node.
    pub fn record(&self, id: NodeId) -> Option<&[u8]> {
        self.held.record(id)
    }

    /// The cut's nodes and held slots (in no particular order): SP records, or DP slots.
    pub fn cut(&self) -> impl Iterator<Item = (NodeId, &[u8])> + '_ {
        self.held
            .cut
            .iter()
            .map(|c| (c.id, self.held.slot_record(c.slot)))
    }

    /// The message that reconnects to this cut without any node being re-sent; `None` while
    /// the session has no cut (before its first Update, or after one failed with elided
    /// records in the cut): open the model afresh then.
    pub fn resume_request(&self) -> Option<ClientMsg> {
        if self.held.cut.is_empty() {
            return None;
        }
        let mut hollow: Vec<NodeId> = self.held.hollow_ids().collect();
        hollow.sort_unstable();
        Some(ClientMsg::Resume {
            model: self.info.name.clone(),
            cut: self.held.cut.iter().map(|c| c.id).collect(),
            hollow,
        })
    }

    /// Held ancestors of the cut whose records were elided.
    pub fn hollow_len(&self) -> usize {
        self.held.hollow_ids().count()
    }

    /// Points the visible cut generates for a camera, without decoding anything.
    pub fn points_to_generate(&self, camera: &Camera, viewport_px: [u32; 2]) -> u64 {
        let g = ViewGeometry::new(camera, viewport_px);
        self.held
            .cut
            .iter()
            .map(|c| u64::from(g.points_to_generate(&c.bounds)))
            .sum()
    }

    /// The cut's nodes that survive culling, decoded, with their point counts.
    pub fn visible_nodes(&self, camera: &Camera, viewport_px: [u32; 2]) -> VisibleSet {
        let g = ViewGeometry::new(camera, viewport_px);
        let mut set = VisibleSet::default();
        for c in &self.held.cut {
            if !g.visibility(&c.bounds).is_visible() {
                set.culled += 1;
                continue;
            }
            let points = g.points_to_generate(&c.bounds);
            // Records were decoded on arrival, so this cannot fail; skip rather than panic.
            if let Ok(node) = self.decoder.decode(self.held.slot_record(c.slot)) {
                set.points_to_generate += u64::from(points);
                set.nodes.push(VisibleNode {
                    id: c.id,
                    node,
                    points,
                });
            }
        }
        set
    }

    /// Heap bytes held by the session.
    pub fn memory_bytes(&self) -> usize {
        self.held.memory_bytes()
    }
}

#[cfg(test)]
mod tests;
