//! The DPs a renderer draws, as slots of GPU records with a dirty list: the streaming session
//! sets, replaces and clears single slots as its cut changes, and a GPU mirror uploads only the
//! slots that changed (`set_dps` of an unchanged set uploads nothing). The software renderer
//! reads the same records, so both paths draw exactly the same thing.

use cas_protocol::dp::DpNode;
use cas_shaders::types::{DP_HAS_COLOR, DP_OCCUPIED, DpDraw};
use thiserror::Error;

#[derive(Debug, Error, PartialEq, Eq)]
pub enum DpStoreError {
    #[error("{colors} colours for {dps} DPs")]
    ColorCount { dps: usize, colors: usize },
    #[error("slot {slot} is beyond the {limit} slots a store may hold")]
    SlotLimit { slot: u32, limit: u32 },
}

/// Most slots a store holds (the Ids output encodes slot + 1 in 24 bits).
pub const MAX_SLOTS: u32 = (1 << 24) - 2;

/// The 64-byte GPU record of `node` (with its colour, if any).
pub fn dp_draw(node: &DpNode, color: Option<[u8; 3]>) -> DpDraw {
    let (packed, flags) = match color {
        Some([r, g, b]) => (
            u32::from(r) | u32::from(g) << 8 | u32::from(b) << 16 | 255 << 24,
            DP_OCCUPIED | DP_HAS_COLOR,
        ),
        None => (0, DP_OCCUPIED),
    };
    DpDraw {
        position: node.position.to_array(),
        lambda_u: node.lambda_u,
        dir_u: node.dir_u.to_array(),
        rho: node.rho(),
        dir_v: node.dir_v.to_array(),
        color: packed,
        half_extent: node.half_extent,
        flags,
        pad: 0,
    }
}

/// Slots of DP records; an empty slot is all zeros (`flags` 0) and draws nothing.
#[derive(Clone, Debug, Default)]
pub struct DpStore {
    records: Vec<DpDraw>,
    occupied: usize,
    /// Slots changed since the last [`DpStore::take_dirty`], unsorted, may repeat.
    dirty: Vec<u32>,
}

impl DpStore {
    pub fn new() -> Self {
        Self::default()
    }

    /// Occupied slots.
    pub fn len(&self) -> usize {
        self.occupied
    }

    pub fn is_empty(&self) -> bool {
        self.occupied == 0
    }

    /// Slots, occupied or not (what a frame iterates).
    pub fn slot_count(&self) -> usize {
        self.records.len()
    }

    pub fn records(&self) -> &[DpDraw] {
        &self.records
    }

    /// Replaces the whole set: slot i holds `dps[i]`, later slots are dropped. Only records
    /// that differ from what the slot held are marked for upload.
    pub fn set_dps(
        &mut self,
        dps: &[DpNode],
        colors: Option<&[[u8; 3]]>,
    ) -> Result<(), DpStoreError> {
        if let Some(c) = colors
            && c.len() != dps.len()
        {
            return Err(DpStoreError::ColorCount {
                dps: dps.len(),
                colors: c.len(),
            });
        }
        if dps.len() > MAX_SLOTS as usize {
            return Err(DpStoreError::SlotLimit {
                slot: MAX_SLOTS,
                limit: MAX_SLOTS,
            });
        }
        self.records.truncate(dps.len());
        for (i, node) in dps.iter().enumerate() {
            let record = dp_draw(node, colors.map(|c| c[i]));
            match self.records.get_mut(i) {
                Some(old) if *old == record => {}
                Some(old) => {
                    *old = record;
                    self.dirty.push(i as u32);
                }
                None => {
                    self.records.push(record);
                    self.dirty.push(i as u32);
                }
            }
        }
        self.occupied = self.records.iter().filter(|r| r.flags != 0).count();
        Ok(())
    }

    /// Puts `node` into `slot` (growing the store with empty slots as needed).
    pub fn set_slot(
        &mut self,
        slot: u32,
        node: &DpNode,
        color: Option<[u8; 3]>,
    ) -> Result<(), DpStoreError> {
        if slot >= MAX_SLOTS {
            return Err(DpStoreError::SlotLimit {
                slot,
                limit: MAX_SLOTS,
            });
        }
        let i = slot as usize;
        if i >= self.records.len() {
            // New empty slots are written too: the GPU buffer may hold stale records there
            // from before the store shrank.
            self.dirty.extend(self.records.len() as u32..slot);
            self.records.resize(i + 1, DpDraw::default());
        }
        let record = dp_draw(node, color);
        if self.records[i] != record {
            self.occupied += usize::from(self.records[i].flags == 0);
            self.records[i] = record;
            self.dirty.push(slot);
        }
        Ok(())
    }

    /// Empties `slot` (no-op when it is empty or beyond the store).
    pub fn clear_slot(&mut self, slot: u32) {
        if let Some(r) = self.records.get_mut(slot as usize)
            && r.flags != 0
        {
            *r = DpDraw::default();
            self.occupied -= 1;
            self.dirty.push(slot);
        }
    }

    /// Drops every slot.
    pub fn clear(&mut self) {
        self.records.clear();
        self.occupied = 0;
        self.dirty.clear();
    }

    /// The changed slots since the last call, sorted and unique (those beyond the current
    /// slot count are dropped).
    pub fn take_dirty(&mut self) -> Vec<u32> {
        let mut dirty = std::mem::take(&mut self.dirty);
        dirty.sort_unstable();
        dirty.dedup();
        dirty.retain(|&s| (s as usize) < self.records.len());
        dirty
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn node(x: f32) -> DpNode {
        DpNode {
            position: Vec3::new(x, 0.0, 0.0),
            dir_u: Vec3::X,
            dir_v: Vec3::Y,
            lambda_u: -1.0,
            lambda_v: -0.5,
            half_extent: [0.1, 0.05],
        }
    }

    #[test]
    fn unchanged_sets_upload_nothing_and_slots_update_alone() {
        let mut store = DpStore::new();
        let dps = [node(0.0), node(1.0), node(2.0)];
        store.set_dps(&dps, None).expect("set");
        assert_eq!(store.take_dirty(), vec![0, 1, 2]);
        store.set_dps(&dps, None).expect("set");
        assert!(store.take_dirty().is_empty());
        store
            .set_slot(1, &node(5.0), Some([1, 2, 3]))
            .expect("slot");
        store.clear_slot(2);
        assert_eq!(store.take_dirty(), vec![1, 2]);
        store.set_slot(5, &node(1.0), None).expect("slot");
        assert_eq!(store.take_dirty(), vec![3, 4, 5]);
        assert_eq!(store.len(), 3);
        assert_eq!(store.records()[1].flags, DP_OCCUPIED | DP_HAS_COLOR);
        assert_eq!(
            store.set_dps(&dps, Some(&[[0; 3]])),
            Err(DpStoreError::ColorCount { dps: 3, colors: 1 })
        );
    }
}
