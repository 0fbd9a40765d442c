//! The server's mirror of one client's tree cut (§5.2.3, Fig 5.7(a)): the cut nodes in tree
//! order (left to right), each with its heap id and breadth-first index so parent, children
//! and sibling are O(1). The thesis threads a `next` pointer through the tree nodes; here the
//! cut is a dense array rewritten into a second, reused buffer on every update, which keeps the
//! per-update pass sequential in memory and free of allocation.
//!
//! The client holds the cut and every ancestor of it (the held set), so a merge needs no
//! payload and a Resume re-sends nothing.

use std::collections::{BinaryHeap, HashSet};
use std::sync::Arc;

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, Update, ViewError, cut_digest_term};
use thiserror::Error;

use super::ServedModel;

/// Why a View or Resume cannot be applied to a mirror.
#[derive(Debug, Error, PartialEq)]
pub enum CutError {
    #[error("bad view: {0}")]
    BadView(#[from] ViewError),
    #[error("resume names no nodes")]
    EmptyCut,
    #[error("resume names {got} nodes but the model has only {max}")]
    TooManyNodes { got: usize, max: usize },
    #[error("node {0:?} is not in the model")]
    UnknownNode(NodeId),
    #[error("node {0:?} is named twice")]
    DuplicateNode(NodeId),
    #[error("resumed cut is not an antichain: a named node lies below another")]
    NotAntichain,
    #[error("resumed cut does not cover leaf {0:?}")]
    NotCovering(NodeId),
}

/// One node of the cut.
#[derive(Clone, Copy, Debug)]
pub(super) struct CutEntry {
    pub id: NodeId,
    pub index: u32,
    /// Transient, set by the refinement pass: culled or below the merge threshold.
    pub mergeable: bool,
    /// Transient: wants a split this update (the heap holds it).
    pub candidate: bool,
}

impl CutEntry {
    pub fn new(id: NodeId, index: u32) -> Self {
        CutEntry {
            id,
            index,
            mergeable: false,
            candidate: false,
        }
    }
}

/// A split waiting in the max-heap, ordered by screen error α¹ (then index, for determinism).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct SplitCandidate {
    /// `f32::to_bits` of a positive finite α¹: orders like the value.
    pub alpha_bits: u32,
    pub index: u32,
}

/// The server's copy of one client's cut.
#[derive(Debug)]
pub struct CutMirror {
    pub(super) model: Arc<ServedModel>,
    pub(super) cut: Vec<CutEntry>,
    /// Second buffer of the pass; swapped with `cut` (capacity kept).
    pub(super) next: Vec<CutEntry>,
    pub(super) heap: BinaryHeap<SplitCandidate>,
    /// Nodes split by the current update, sorted before the cut is rebuilt.
    pub(super) split_nodes: Vec<u32>,
    pub(super) expand_stack: Vec<u32>,
    pub(super) digest: u64,
    pub(super) seq: u64,
}

impl CutMirror {
    fn empty(model: Arc<ServedModel>) -> Self {
        CutMirror {
            model,
            cut: Vec::new(),
            next: Vec::new(),
            heap: BinaryHeap::new(),
            split_nodes: Vec::new(),
            expand_stack: Vec::new(),
            digest: 0,
            seq: 0,
        }
    }

    /// A new session: the root, then every internal node above half the maximum depth split
    /// (the thesis' initial cut), in breadth-first order so each split names a cut node.
    pub fn new(model: Arc<ServedModel>) -> (CutMirror, Update) {
        let mut m = CutMirror::empty(model);
        let model = Arc::clone(&m.model);
        let half_depth = model.max_depth() / 2;
        let mut ops = vec![DeltaOp::Root {
            record: model.record(0).to_vec(),
        }];
        // Breadth-first indices are level order, so walking them in order splits parents
        // before their children.
        for index in 0..model.node_count() as u32 {
            let id = model.node_id(index);
            if id.depth().unwrap_or(0) >= half_depth {
                break;
            }
            if let Some(fc) = model.first_child(index) {
                ops.push(DeltaOp::Split {
                    node: id,
                    children: model.sibling_records(fc).to_vec(),
                });
            }
        }
        // The same cut in tree order: depth first, left child first.
        let mut stack = vec![0u32];
        while let Some(index) = stack.pop() {
            let id = model.node_id(index);
            match model.first_child(index) {
                Some(fc) if id.depth().unwrap_or(0) < half_depth => stack.extend([fc + 1, fc]),
                _ => m.push_entry(CutEntry::new(id, index)),
            }
        }
        let update = m.make_update(0, ops, true);
        (m, update)
    }

    /// A reconnect: the client names its cut. Checks that every id exists, none repeats, none
    /// lies below another and together they cover every leaf; the answer carries no ops and
    /// so no payload, only the cut's length and digest for the client to confirm.
    pub fn resume(
        model: Arc<ServedModel>,
        cut: &[NodeId],
    ) -> Result<(CutMirror, Update), CutError> {
        if cut.is_empty() {
            return Err(CutError::EmptyCut);
        }
        if cut.len() > model.node_count() {
            return Err(CutError::TooManyNodes {
                got: cut.len(),
                max: model.node_count(),
            });
        }
        let mut named = HashSet::with_capacity(cut.len());
        for &id in cut {
            let index = model.index_of(id).ok_or(CutError::UnknownNode(id))?;
            if !named.insert(index) {
                return Err(CutError::DuplicateNode(id));
            }
        }
        let mut m = CutMirror::empty(Arc::clone(&model));
        m.cut.reserve(cut.len());
        // Walk down from the root, stopping at named nodes: visits only the ancestors of the cut
        // (fewer than the cut's size) unless a leaf turns out uncovered.
        let mut stack = vec![0u32];
        while let Some(index) = stack.pop() {
            if named.contains(&index) {
                m.push_entry(CutEntry::new(model.node_id(index), index));
            } else if let Some(fc) = model.first_child(index) {
                stack.extend([fc + 1, fc]);
            } else {
                return Err(CutError::NotCovering(model.node_id(index)));
            }
        }
        if m.cut.len() != named.len() {
            return Err(CutError::NotAntichain);
        }
        let update = m.make_update(0, Vec::new(), true);
        Ok((m, update))
    }

    fn push_entry(&mut self, entry: CutEntry) {
        self.digest = self.digest.wrapping_add(cut_digest_term(entry.id));
        self.cut.push(entry);
    }

    pub(super) fn make_update(
        &mut self,
        view_seq: u32,
        ops: Vec<DeltaOp>,
        converged: bool,
    ) -> Update {
        let update = Update {
            seq: self.seq,
            view_seq,
            ops,
            cut_len: self.cut.len() as u32,
            cut_digest: self.digest,
            converged,
        };
        self.seq += 1;
        update
    }

    pub fn model(&self) -> &Arc<ServedModel> {
        &self.model
    }

    pub fn cut_len(&self) -> usize {
        self.cut.len()
    }

    /// Wrapping sum of `cut_digest_term` over the cut, as each Update carries.
    pub fn digest(&self) -> u64 {
        self.digest
    }

    /// The cut's node ids in tree order (left to right).
    pub fn cut_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.cut.iter().map(|e| e.id)
    }

    /// The cut's breadth-first node indices in tree order.
    pub fn cut_indices(&self) -> impl Iterator<Item = u32> + '_ {
        self.cut.iter().map(|e| e.index)
    }

    /// Heap bytes this session holds (the per-session memory cap compares this).
    pub fn memory_bytes(&self) -> usize {
        size_of::<Self>()
            + (self.cut.capacity() + self.next.capacity()) * size_of::<CutEntry>()
            + self.heap.capacity() * size_of::<SplitCandidate>()
            + (self.split_nodes.capacity() + self.expand_stack.capacity()) * 4
    }
}
