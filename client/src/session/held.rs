//! Storage of the held set (the cut and every ancestor of it, §5.2.3): node records in one slab
//! with a free list, an id → slot map, and the cut as a dense array with each entry's culling
//! data decoded once, so drawing a frame scans the cut without hashing or decoding.
//!
//! An ancestor whose record the server elided is held *hollow*: in the map, with no slot.
//! While an Update is applied a hollow node may pass through the cut (created, then split
//! again; or merged into, then folded away); it is then counted, not stored in the dense cut.

use std::collections::HashMap;
use std::hash::{BuildHasher, Hasher};

use cas_protocol::NodeId;
use cas_protocol::msg::cut_digest_term;
use cas_protocol::view::NodeBounds;

/// Hashes heap ids with one keyed splitmix64 finalizer: the held map is looked up several
/// times per op, and SipHash was the larger part of applying an Update. The key comes from the
/// standard library's per-process random keys, so a server cannot choose colliding ids.
#[derive(Clone, Debug)]
struct IdHash {
    key: u64,
}

impl IdHash {
    fn new() -> Self {
        IdHash {
            key: std::collections::hash_map::RandomState::new().hash_one(0x9e37_79b9_7f4a_7c15u64),
        }
    }
}

impl BuildHasher for IdHash {
    type Hasher = IdHasher;

    fn build_hasher(&self) -> IdHasher {
        IdHasher { state: self.key }
    }
}

#[derive(Debug)]
struct IdHasher {
    state: u64,
}

impl Hasher for IdHasher {
    fn write(&mut self, bytes: &[u8]) {
        // Not used by NodeId (one u64); kept correct for any other input.
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    #[inline]
    fn write_u64(&mut self, v: u64) {
        let mut z = (self.state ^ v).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        self.state = z ^ (z >> 31);
    }

    fn finish(&self) -> u64 {
        self.state
    }
}

/// Marks a held node that is an ancestor of the cut, not in it.
const NOT_IN_CUT: u32 = u32::MAX;
/// Marks a hollow node in the cut (only while an Update is applied).
const HOLLOW_IN_CUT: u32 = u32::MAX - 1;
/// The slot of a hollow node.
const HOLLOW_SLOT: u32 = u32::MAX;

#[derive(Clone, Copy, Debug)]
struct Held {
    slot: u32,
    cut_pos: u32,
}

/// One node of the cut.
#[derive(Clone, Copy, Debug)]
pub(super) struct CutNode {
    pub id: NodeId,
    pub slot: u32,
    pub bounds: NodeBounds,
}

#[derive(Debug)]
pub(super) struct HeldSet {
    record_len: usize,
    held: HashMap<NodeId, Held, IdHash>,
    records: Vec<u8>,
    free_slots: Vec<u32>,
    pub cut: Vec<CutNode>,
    pub digest: u64,
    /// Hollow nodes in the cut (see the module doc).
    hollow_in_cut: usize,
}

impl HeldSet {
    pub fn new(record_len: usize) -> Self {
        HeldSet {
            record_len,
            held: HashMap::with_hasher(IdHash::new()),
            records: Vec::new(),
            free_slots: Vec::new(),
            cut: Vec::new(),
            digest: 0,
            hollow_in_cut: 0,
        }
    }

    pub fn clear(&mut self) {
        self.held.clear();
        self.records.clear();
        self.free_slots.clear();
        self.cut.clear();
        self.digest = 0;
        self.hollow_in_cut = 0;
    }

    pub fn len(&self) -> usize {
        self.held.len()
    }

    pub fn is_held(&self, id: NodeId) -> bool {
        self.held.contains_key(&id)
    }

    pub fn in_cut(&self, id: NodeId) -> bool {
        self.held.get(&id).is_some_and(|h| h.cut_pos != NOT_IN_CUT)
    }

    pub fn is_hollow(&self, id: NodeId) -> bool {
        self.held.get(&id).is_some_and(|h| h.slot == HOLLOW_SLOT)
    }

    /// Hollow nodes in the cut: zero between Updates.
    pub fn hollow_in_cut(&self) -> usize {
        self.hollow_in_cut
    }

    /// Held ancestors of the cut without a record.
    pub fn hollow_ids(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.held
            .iter()
            .filter(|(_, h)| h.slot == HOLLOW_SLOT && h.cut_pos == NOT_IN_CUT)
            .map(|(&id, _)| id)
    }

    /// The record of a held node that has one.
    pub fn record(&self, id: NodeId) -> Option<&[u8]> {
        self.held
            .get(&id)
            .filter(|h| h.slot != HOLLOW_SLOT)
            .map(|h| self.slot_record(h.slot))
    }

    pub fn slot_record(&self, slot: u32) -> &[u8] {
        let Some(start) = (slot as usize).checked_mul(self.record_len) else {
            return &[];
        };
        self.records
            .get(start..start.saturating_add(self.record_len))
            .unwrap_or(&[])
    }

    /// Holds a node without its record (the caller checked it is not held).
    pub fn insert_hollow(&mut self, id: NodeId) {
        self.held.insert(
            id,
            Held {
                slot: HOLLOW_SLOT,
                cut_pos: NOT_IN_CUT,
            },
        );
    }

    /// Gives a hollow node its record; it must not be in the cut (the caller checked both).
    pub fn fill(&mut self, id: NodeId, record: &[u8]) {
        if self.is_hollow(id) && !self.in_cut(id) {
            self.insert(id, record);
        }
    }

    /// Stores a record for a node not yet held (the caller checked it is not).
    pub fn insert(&mut self, id: NodeId, record: &[u8]) {
        let slot = match self.free_slots.pop() {
            Some(slot) => {
                let start = slot as usize * self.record_len;
                self.records[start..start + self.record_len].copy_from_slice(record);
                slot
            }
            None => {
                let slot = (self.records.len() / self.record_len.max(1)) as u32;
                self.records.extend_from_slice(record);
                slot
            }
        };
        self.held.insert(
            id,
            Held {
                slot,
                cut_pos: NOT_IN_CUT,
            },
        );
    }

    /// Forgets a held node that is not in the cut.
    pub fn remove(&mut self, id: NodeId) {
        if let Some(h) = self.held.remove(&id)
            && h.slot != HOLLOW_SLOT
        {
            self.free_slots.push(h.slot);
        }
    }

    /// Puts a hollow node into the cut, for the rest of the Update being applied.
    pub fn enter_cut_hollow(&mut self, id: NodeId) {
        if let Some(h) = self.held.get_mut(&id)
            && h.slot == HOLLOW_SLOT
            && h.cut_pos == NOT_IN_CUT
        {
            h.cut_pos = HOLLOW_IN_CUT;
            self.hollow_in_cut += 1;
            self.digest = self.digest.wrapping_add(cut_digest_term(id));
        }
    }

    /// Puts a held node into the cut.
    pub fn enter_cut(&mut self, id: NodeId, bounds: NodeBounds) {
        if let Some(h) = self.held.get_mut(&id)
            && h.cut_pos == NOT_IN_CUT
            && h.slot != HOLLOW_SLOT
        {
            h.cut_pos = self.cut.len() as u32;
            self.cut.push(CutNode {
                id,
                slot: h.slot,
                bounds,
            });
            self.digest = self.digest.wrapping_add(cut_digest_term(id));
        }
    }

    /// Takes a node out of the cut (it stays held).
    pub fn leave_cut(&mut self, id: NodeId) {
        let Some(h) = self.held.get_mut(&id) else {
            return;
        };
        let pos = h.cut_pos as usize;
        if h.cut_pos == HOLLOW_IN_CUT {
            h.cut_pos = NOT_IN_CUT;
            self.hollow_in_cut -= 1;
            self.digest = self.digest.wrapping_sub(cut_digest_term(id));
            return;
        }
        if h.cut_pos == NOT_IN_CUT || pos >= self.cut.len() {
            return;
        }
        h.cut_pos = NOT_IN_CUT;
        self.cut.swap_remove(pos);
        if let Some(moved) = self.cut.get(pos).map(|c| c.id)
            && let Some(m) = self.held.get_mut(&moved)
        {
            m.cut_pos = pos as u32;
        }
        self.digest = self.digest.wrapping_sub(cut_digest_term(id));
    }

    pub fn memory_bytes(&self) -> usize {
        self.records.capacity()
            + self.held.capacity() * (size_of::<NodeId>() + size_of::<Held>() + 8)
            + self.free_slots.capacity() * 4
            + self.cut.capacity() * size_of::<CutNode>()
    }
}
