//! The client's node store: every node of the drawn cut in a slot of a dense array, with a
//! slot allocator (lowest free slot first, so the array stays compact) and a dirty list.
//! The GPU renderer mirrors exactly the dirty slots into its node buffer, so a delta of k
//! nodes costs k records of upload, never the whole cut; the CPU paths read the same slots.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};

use cas_protocol::view::NodeBounds;
use cas_protocol::{NodeId, SpNode};
use cas_shaders::types::GpuNode;
use thiserror::Error;

use super::gpu_node::encode_node;

/// Index of a node in the store (and in the GPU node buffer).
pub type Slot = u32;

/// Why a node cannot be stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Error)]
pub enum StoreError {
    #[error("node {0:?} has a non-finite value")]
    NonFinite(NodeId),
    #[error("node store is full ({0} slots)")]
    Full(usize),
}

/// One stored node with what every renderer derives from it once.
#[derive(Clone, Debug)]
pub struct StoredNode {
    pub id: NodeId,
    pub node: SpNode,
    pub bounds: NodeBounds,
    pub gpu: GpuNode,
}

/// Slots of the drawn cut; see the module docs.
#[derive(Debug, Default)]
pub struct NodeStore {
    slots: Vec<Option<StoredNode>>,
    free: BinaryHeap<Reverse<Slot>>,
    by_id: HashMap<NodeId, Slot>,
    dirty: Vec<Slot>,
    is_dirty: Vec<bool>,
}

/// Largest slot count: slot indices and GPU offsets are u32.
const MAX_SLOTS: usize = u32::MAX as usize / 2;

impl NodeStore {
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores `node` under `id` (replacing a node already stored under it, in place).
    pub fn insert(&mut self, id: NodeId, node: &SpNode) -> Result<Slot, StoreError> {
        let stored = StoredNode {
            id,
            node: *node,
            bounds: NodeBounds::from_node(node),
            gpu: encode_node(id, node).ok_or(StoreError::NonFinite(id))?,
        };
        let slot = match self.by_id.get(&id) {
            Some(&slot) => slot,
            None => match self.free.pop() {
                Some(Reverse(slot)) => slot,
                None => {
                    if self.slots.len() >= MAX_SLOTS {
                        return Err(StoreError::Full(self.slots.len()));
                    }
                    self.slots.push(None);
                    self.is_dirty.push(false);
                    (self.slots.len() - 1) as Slot
                }
            },
        };
        self.slots[slot as usize] = Some(stored);
        self.by_id.insert(id, slot);
        self.mark(slot);
        Ok(slot)
    }

    /// Sets the light visibility of a stored node (1 = lit); `false` when `id` is not stored.
    /// Only a change marks the slot dirty.
    pub fn set_visibility(&mut self, id: NodeId, visibility: f32) -> bool {
        let Some(&slot) = self.by_id.get(&id) else {
            return false;
        };
        let v = if visibility.is_finite() {
            visibility.clamp(0.0, 1.0)
        } else {
            1.0
        };
        if let Some(stored) = self.slots[slot as usize].as_mut()
            && stored.gpu.visibility != v
        {
            stored.gpu.visibility = v;
            self.mark(slot);
        }
        true
    }

    /// Frees the slot of `id`; `None` when it was not stored.
    pub fn remove(&mut self, id: NodeId) -> Option<Slot> {
        let slot = self.by_id.remove(&id)?;
        self.slots[slot as usize] = None;
        self.free.push(Reverse(slot));
        self.mark(slot);
        Some(slot)
    }

    /// Makes the store hold exactly `nodes`: removes every other id, inserts the new ones
    /// (ids already stored keep their slot and are not re-uploaded). Returns the ids that
    /// could not be stored.
    pub fn sync_with<'a>(
        &mut self,
        nodes: impl IntoIterator<Item = (NodeId, &'a SpNode)>,
    ) -> Vec<(NodeId, StoreError)> {
        let wanted: HashMap<NodeId, &SpNode> = nodes.into_iter().collect();
        let stale: Vec<NodeId> = self
            .by_id
            .keys()
            .filter(|id| !wanted.contains_key(id))
            .copied()
            .collect();
        for id in stale {
            self.remove(id);
        }
        let mut failed = Vec::new();
        for (id, node) in wanted {
            if !self.by_id.contains_key(&id)
                && let Err(e) = self.insert(id, node)
            {
                failed.push((id, e));
            }
        }
        failed
    }

    pub fn clear(&mut self) {
        let ids: Vec<NodeId> = self.by_id.keys().copied().collect();
        for id in ids {
            self.remove(id);
        }
    }

    fn mark(&mut self, slot: Slot) {
        if !std::mem::replace(&mut self.is_dirty[slot as usize], true) {
            self.dirty.push(slot);
        }
    }

    /// Slots changed since the last call, ascending, and forgets them.
    pub fn take_dirty(&mut self) -> Vec<Slot> {
        let mut dirty = std::mem::take(&mut self.dirty);
        for &s in &dirty {
            self.is_dirty[s as usize] = false;
        }
        dirty.sort_unstable();
        dirty
    }

    /// Marks every slot dirty (a renderer that lost its buffers asks for all of them).
    pub fn mark_all_dirty(&mut self) {
        for slot in 0..self.slots.len() as Slot {
            self.mark(slot);
        }
    }

    /// The GPU record of a slot; an empty slot is all zero (flags 0 = unoccupied).
    pub fn gpu_record(&self, slot: Slot) -> GpuNode {
        self.slots
            .get(slot as usize)
            .and_then(Option::as_ref)
            .map_or_else(GpuNode::default, |s| s.gpu)
    }

    /// Slot count including free slots below the highest used one.
    pub fn slot_count(&self) -> usize {
        self.slots.len()
    }

    /// Stored nodes.
    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    pub fn slot_of(&self, id: NodeId) -> Option<Slot> {
        self.by_id.get(&id).copied()
    }

    pub fn get(&self, slot: Slot) -> Option<&StoredNode> {
        self.slots.get(slot as usize).and_then(Option::as_ref)
    }

    /// All slots in order (`None` = free), for the CPU paths.
    pub fn slots(&self) -> &[Option<StoredNode>] {
        &self.slots
    }

    /// Occupied slots with their nodes.
    pub fn iter(&self) -> impl Iterator<Item = (Slot, &StoredNode)> {
        self.slots
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.as_ref().map(|s| (i as Slot, s)))
    }
}

#[cfg(test)]
mod tests;
