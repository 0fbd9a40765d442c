//! Elided records (see [`DeltaOp`]): a node an Update creates and splits again travels without
//! its record, and the mirror remembers that the client holds it hollow, so that a later Merge
//! into it carries the record. From scratch about half the records of an Update are of such
//! nodes.
//!
//! Only statistical models elide: a differential model's payloads are colour-grouped blocks
//! of both siblings, prepared once per pair.

use std::collections::HashSet;

use cas_protocol::msg::{DeltaOp, Elided};

use super::mirror::CutMirror;

/// The ancestors of the cut that the client holds without a record, by breadth-first index.
#[derive(Debug, Default)]
pub(super) struct Hollow {
    nodes: HashSet<u32>,
}

impl Hollow {
    pub fn contains(&self, index: u32) -> bool {
        self.nodes.contains(&index)
    }

    pub fn insert(&mut self, index: u32) {
        self.nodes.insert(index);
    }

    /// Whether `index` was hollow.
    pub fn remove(&mut self, index: u32) -> bool {
        self.nodes.remove(&index)
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn indices(&self) -> impl Iterator<Item = u32> + '_ {
        self.nodes.iter().copied()
    }

    /// Gives back capacity far above what is held, keeping at least `keep` places.
    pub fn trim(&mut self, keep: usize) {
        if self.nodes.capacity() > keep.max(4 * self.nodes.len()) {
            self.nodes.shrink_to(keep.max(2 * self.nodes.len()));
        }
    }

    pub fn memory_bytes(&self) -> usize {
        // hashbrown: a control byte and the value per bucket.
        self.nodes.capacity() * (size_of::<u32>() + 1)
    }
}

impl CutMirror {
    /// Whether this mirror's model elides records.
    pub(super) fn elides(&self) -> bool {
        self.model.record_len() > 0
    }

    /// After the splits of an Update: each Split op (in `ops` order, `order[k]` the index of
    /// the k-th split node) drops the records of its children that this Update splits too,
    /// and those children become hollow. `sorted` holds the same indices, ascending.
    pub(super) fn elide_split_records(
        &mut self,
        ops: &mut [DeltaOp],
        order: &[u32],
        sorted: &[u32],
    ) {
        if !self.elides() {
            return;
        }
        let model = std::sync::Arc::clone(&self.model);
        let splits = ops.iter_mut().filter_map(|op| match op {
            DeltaOp::Split {
                children, elided, ..
            } => Some((children, elided)),
            _ => None,
        });
        for ((children, elided), &index) in splits.zip(order) {
            let Some(fc) = model.first_child(index) else {
                continue;
            };
            let split_again = |i: u32| sorted.binary_search(&i).is_ok();
            *elided = Elided {
                left: split_again(fc),
                right: split_again(fc + 1),
            };
            if *elided == Elided::NONE {
                continue;
            }
            let mut kept = Vec::with_capacity(model.record_len());
            for (child, gone) in [(fc, elided.left), (fc + 1, elided.right)] {
                if gone {
                    self.hollow.insert(child);
                } else {
                    kept.extend_from_slice(model.record(child));
                }
            }
            *children = kept;
        }
    }

    /// After the merge pass: a Merge into a hollow node that stays in the cut gets the node's
    /// record; one that a later Merge of the same Update folds away gets none. Either way the
    /// node is no longer hollow. `order[k]` is the index of the k-th Merge's node.
    pub(super) fn attach_merge_records(&mut self, ops: &mut [DeltaOp], order: &[u32]) {
        if self.hollow.len() == 0 || order.is_empty() {
            return;
        }
        let model = std::sync::Arc::clone(&self.model);
        let mut sorted = order.to_vec();
        sorted.sort_unstable();
        let merges = ops.iter_mut().filter_map(|op| match op {
            DeltaOp::Merge { record, .. } => Some(record),
            _ => None,
        });
        for (record, &index) in merges.zip(order) {
            if !self.hollow.remove(index) {
                continue;
            }
            let folded_away = model
                .parent(index)
                .is_some_and(|p| sorted.binary_search(&p).is_ok());
            if !folded_away {
                *record = Some(model.record(index).to_vec());
            }
        }
    }
}
