//! The server's mirror of one client's tree cut (§5.2.3, Fig 5.7(a)): the cut nodes in tree
//! order (left to right), each by its breadth-first index, so parent, children, sibling and
//! heap id are O(1) lookups in the model. The thesis threads a `next` pointer through the tree
//! nodes; here the cut is a dense array that the per-update pass compacts in place (merges only
//! shrink it) and that splits then expand in place: the pass stays sequential in memory and
//! free of allocation, and a client costs one cut-sized buffer.
//!
//! The client holds the cut and every ancestor of it (the held set), so a merge needs no
//! payload and a Resume re-sends nothing; the ancestors it holds without a record (elided,
//! [`super::elide`]) are the mirror's hollow set.

use std::collections::{BinaryHeap, HashSet};
use std::sync::Arc;

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, Elided, Update, ViewError, cut_digest_term};
use thiserror::Error;

use super::ServedModel;
use super::coherence::Coherence;
use super::elide::Hollow;
use super::entry::CutEntry;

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
    #[error("resume names {0:?} as held without a record, but it is not an ancestor of the cut")]
    HollowNotAncestor(NodeId),
}

/// A split waiting in the max-heap, ordered by screen error α¹ (then index, for determinism).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct SplitCandidate {
    /// `f32::to_bits` of a positive finite α¹: orders like the value.
    pub alpha_bits: u32,
    pub index: u32,
    /// Created by this Update's splits: its record is in the payload until it is split too
    /// (and elided).
    pub fresh: bool,
}

/// One split node's replacement in the rebuilt cut: `expanded[start..start + len]` takes the
/// place of `cut[pos]`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Expansion {
    pub pos: u32,
    pub start: u32,
    pub len: u32,
}

/// The server's copy of one client's cut.
#[derive(Debug)]
pub struct CutMirror {
    pub(super) model: Arc<ServedModel>,
    pub(super) cut: Vec<CutEntry>,
    /// The entries that replace the split nodes when the cut is rebuilt (capacity kept).
    pub(super) expanded: Vec<CutEntry>,
    /// Where each of those expansions goes, ascending by position.
    pub(super) expansions: Vec<Expansion>,
    pub(super) heap: BinaryHeap<SplitCandidate>,
    /// Nodes split by the current update, sorted before the cut is rebuilt.
    pub(super) split_nodes: Vec<u32>,
    /// Nodes merged into by the current update, in the order of its Merge ops.
    pub(super) merged: Vec<u32>,
    /// Ancestors of the cut the client holds without a record.
    pub(super) hollow: Hollow,
    /// Positions in the compacted cut of the entries the pass put on the heap, ascending.
    pub(super) candidate_pos: Vec<u32>,
    pub(super) expand_stack: Vec<u32>,
    pub(super) digest: u64,
    pub(super) seq: u64,
    /// Recent poses, so nodes a camera step cannot change are skipped.
    pub(super) coherence: Coherence,
    /// Test every node every update (the reference the skipping is checked against).
    pub(super) full_pass: bool,
    /// Cut nodes the last update tested (the others kept their verdicts).
    pub(super) tested: usize,
}

impl CutMirror {
    fn empty(model: Arc<ServedModel>) -> Self {
        let pivot = model.bounds(0).center;
        CutMirror {
            model,
            cut: Vec::new(),
            expanded: Vec::new(),
            expansions: Vec::new(),
            heap: BinaryHeap::new(),
            split_nodes: Vec::new(),
            merged: Vec::new(),
            hollow: Hollow::default(),
            candidate_pos: Vec::new(),
            expand_stack: Vec::new(),
            digest: 0,
            seq: 0,
            coherence: Coherence::new(pivot),
            full_pass: false,
            tested: 0,
        }
    }

    /// A new session: the root, then every internal node above half the maximum depth split
    /// (the thesis' initial cut), in breadth-first order so each split names a cut node. The
    /// records of the nodes split again (all but the cut's) are elided.
    pub fn new(model: Arc<ServedModel>) -> (CutMirror, Update) {
        let mut m = CutMirror::empty(model);
        let model = Arc::clone(&m.model);
        let half_depth = model.max_depth() / 2;
        let elides = m.elides();
        // Breadth-first indices are level order, so walking them in order splits parents
        // before their children.
        let splits_at = |index: u32| {
            model.first_child(index).is_some()
                && model.node_id(index).depth().unwrap_or(0) < half_depth
        };
        let root_split = elides && splits_at(0);
        let mut ops = vec![DeltaOp::Root {
            record: (!root_split).then(|| model.record(0).to_vec()),
        }];
        if root_split {
            m.hollow.insert(0);
        }
        for index in 0..model.node_count() as u32 {
            let id = model.node_id(index);
            if id.depth().unwrap_or(0) >= half_depth {
                break;
            }
            let Some(fc) = model.first_child(index) else {
                continue;
            };
            let elided = Elided {
                left: elides && splits_at(fc),
                right: elides && splits_at(fc + 1),
            };
            let children = if elided == Elided::NONE {
                model.sibling_records(fc).to_vec()
            } else {
                let mut kept = Vec::with_capacity(model.record_len());
                for (child, gone) in [(fc, elided.left), (fc + 1, elided.right)] {
                    if gone {
                        m.hollow.insert(child);
                    } else {
                        kept.extend_from_slice(model.record(child));
                    }
                }
                kept
            };
            ops.push(DeltaOp::Split {
                node: id,
                children,
                elided,
            });
        }
        // The same cut in tree order: depth first, left child first.
        let mut stack = vec![0u32];
        while let Some(index) = stack.pop() {
            let id = model.node_id(index);
            let first_child = model.first_child(index);
            match first_child {
                Some(fc) if id.depth().unwrap_or(0) < half_depth => stack.extend([fc + 1, fc]),
                _ => m.push_entry(CutEntry::new(index, first_child.is_none())),
            }
        }
        let update = m.make_update(0, ops, true);
        (m, update)
    }

    /// A reconnect: the client names its cut and the ancestors it holds without a record.
    /// Checks that every id exists, none repeats, none lies below another, together they cover
    /// every leaf, and every hollow one is an ancestor of the cut; the answer carries no ops
    /// and so no payload, only the cut's length and digest for the client to confirm.
    pub fn resume(
        model: Arc<ServedModel>,
        cut: &[NodeId],
        hollow: &[NodeId],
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
        if hollow.len() > cut.len() {
            return Err(CutError::TooManyNodes {
                got: hollow.len(),
                max: cut.len(),
            });
        }
        let mut hollow_named = HashSet::with_capacity(hollow.len());
        for &id in hollow {
            let index = model.index_of(id).ok_or(CutError::HollowNotAncestor(id))?;
            if !hollow_named.insert(index) {
                return Err(CutError::DuplicateNode(id));
            }
        }
        let mut m = CutMirror::empty(Arc::clone(&model));
        m.cut.reserve(cut.len());
        // Walk down from the root, stopping at named nodes: visits only the ancestors of the cut
        // (fewer than the cut's size) unless a leaf turns out uncovered.
        let mut stack = vec![0u32];
        while let Some(index) = stack.pop() {
            let first_child = model.first_child(index);
            if named.contains(&index) {
                m.push_entry(CutEntry::new(index, first_child.is_none()));
            } else if let Some(fc) = first_child {
                if hollow_named.contains(&index) {
                    m.hollow.insert(index);
                }
                stack.extend([fc + 1, fc]);
            } else {
                return Err(CutError::NotCovering(model.node_id(index)));
            }
        }
        if m.cut.len() != named.len() {
            return Err(CutError::NotAntichain);
        }
        if m.hollow.len() != hollow_named.len()
            && let Some(&stray) = hollow_named.iter().find(|&&i| !m.hollow.contains(i))
        {
            return Err(CutError::HollowNotAncestor(model.node_id(stray)));
        }
        let update = m.make_update(0, Vec::new(), true);
        Ok((m, update))
    }

    fn push_entry(&mut self, entry: CutEntry) {
        self.digest = self
            .digest
            .wrapping_add(cut_digest_term(self.model.node_id(entry.index)));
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

    /// Turns off the skipping of nodes a camera step cannot change: every update tests every
    /// cut node. The Updates are the same either way; this is the reference for tests and
    /// benchmarks.
    pub fn set_full_pass(&mut self, full: bool) {
        self.full_pass = full;
    }

    /// Cut nodes the last View's pass tested; the rest kept a verdict the camera motion could
    /// not change.
    pub fn last_tested(&self) -> usize {
        self.tested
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
        self.cut.iter().map(|e| self.model.node_id(e.index))
    }

    /// The ancestors of the cut the client holds without a record, in no order.
    pub fn hollow_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.hollow.indices().map(|i| self.model.node_id(i))
    }

    /// The cut's breadth-first node indices in tree order.
    pub fn cut_indices(&self) -> impl Iterator<Item = u32> + '_ {
        self.cut.iter().map(|e| e.index)
    }

    /// Heap bytes this session holds (the per-session memory cap compares this).
    pub fn memory_bytes(&self) -> usize {
        size_of::<Self>()
            + (self.cut.capacity() + self.expanded.capacity()) * size_of::<CutEntry>()
            + self.expansions.capacity() * size_of::<Expansion>()
            + self.heap.capacity() * size_of::<SplitCandidate>()
            + self.hollow.memory_bytes()
            + (self.split_nodes.capacity()
                + self.merged.capacity()
                + self.candidate_pos.capacity()
                + self.expand_stack.capacity())
                * 4
    }
}
