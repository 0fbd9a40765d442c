//! The COPC octree hierarchy: the node map and the hierarchy pages it was read
//! from. Pages are kept with their own file offset and byte size because a viewer fetches
//! them one ranged request each, the first time it needs an entry in one; the byte
//! accounting in [`super::stream`] is only exact if every page is known.
//!
//! A page is a run of 32-byte entries (VoxelKey as 4 × i32, offset u64, byte_size i32,
//! point_count i32). point_count −1 points at a child page, 0 is an empty node, > 0 a LAZ
//! chunk of that many points. Reading walks the pages from the root page named in the COPC
//! info VLR, refusing pages outside the hierarchy EVLR, overlapping or revisited pages (which
//! is what makes a page loop terminate), keys outside their page's subtree and chunks outside
//! the point data.

use std::collections::{BTreeMap, HashSet};
use std::io::{Read, Seek};
use std::ops::Range;

use super::error::CopcError;
use super::key::VoxelKey;
use super::read::{array_at, read_at};

/// Bytes of one hierarchy entry.
pub const ENTRY_BYTES: u64 = 32;

/// One octree node: where its LAZ chunk lies (0, 0 for an empty node) and which page holds
/// its entry (an index into [`Hierarchy::pages`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Node {
    pub offset: u64,
    pub byte_size: u64,
    pub point_count: u32,
    pub page: usize,
}

impl Node {
    pub fn has_chunk(&self) -> bool {
        self.point_count > 0
    }

    /// The chunk's file byte range (empty for an empty node).
    pub fn chunk_range(&self) -> Range<u64> {
        self.offset..self.offset + self.byte_size
    }
}

/// One hierarchy page: the key whose subtree it describes (the root for the root page), its
/// file range, and the page holding the entry that points at it (`None` for the root page).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HierarchyPage {
    pub key: VoxelKey,
    pub offset: u64,
    pub byte_size: u64,
    pub parent: Option<usize>,
}

/// Every node of the octree and every page it was read from.
#[derive(Clone, Debug, Default)]
pub struct Hierarchy {
    pages: Vec<HierarchyPage>,
    nodes: BTreeMap<VoxelKey, Node>,
}

/// Where pages and chunks are allowed to lie.
#[derive(Clone, Debug)]
pub(crate) struct Bounds {
    /// The hierarchy EVLR's payload.
    pub hierarchy: Range<u64>,
    /// From the offset to point data to the first EVLR (or the end of the file).
    pub point_data: Range<u64>,
    pub file_len: u64,
}

struct PendingPage {
    key: VoxelKey,
    offset: u64,
    size: u64,
    parent: Option<usize>,
}

impl Hierarchy {
    /// Reads the root page and every page reachable from it.
    pub(crate) fn read<R: Read + Seek>(
        reader: &mut R,
        root_offset: u64,
        root_size: u64,
        bounds: &Bounds,
    ) -> Result<Hierarchy, CopcError> {
        let mut hierarchy = Hierarchy::default();
        // Page start -> end, to refuse a revisited page (a loop) or overlapping ones.
        let mut ranges = BTreeMap::<u64, u64>::new();
        let mut page_keys = HashSet::new();
        let mut pending = vec![PendingPage {
            key: VoxelKey::ROOT,
            offset: root_offset,
            size: root_size,
            parent: None,
        }];
        while let Some(page) = pending.pop() {
            check_page(&page, bounds, &mut ranges)?;
            let bytes = read_at(
                reader,
                page.offset,
                page.size,
                "hierarchy page",
                bounds.file_len,
            )?;
            let index = hierarchy.pages.len();
            hierarchy.pages.push(HierarchyPage {
                key: page.key,
                offset: page.offset,
                byte_size: page.size,
                parent: page.parent,
            });
            for raw in bytes.chunks_exact(ENTRY_BYTES as usize) {
                let entry = RawEntry::parse(raw);
                let key = entry.key;
                if !key.is_valid() {
                    return Err(CopcError::BadEntry {
                        key,
                        reason: "key outside its level's grid",
                    });
                }
                if !page.key.contains(key) {
                    return Err(CopcError::BadEntry {
                        key,
                        reason: "key outside its page's subtree",
                    });
                }
                match entry.point_count {
                    -1 => {
                        if key == page.key || !page_keys.insert(key) {
                            return Err(CopcError::BadEntry {
                                key,
                                reason: "second page for one key",
                            });
                        }
                        let size = u64::try_from(entry.byte_size).unwrap_or(0);
                        pending.push(PendingPage {
                            key,
                            offset: entry.offset,
                            size,
                            parent: Some(index),
                        });
                    }
                    count => {
                        let node = data_node(key, &entry, count, index, bounds)?;
                        if hierarchy.nodes.insert(key, node).is_some() {
                            return Err(CopcError::DuplicateNode(key));
                        }
                    }
                }
            }
        }
        hierarchy.add_page_only_keys();
        hierarchy.check_parents()?;
        Ok(hierarchy)
    }

    /// A key that only appears as a page reference (its page holds its descendants but not
    /// itself) still has to exist for a top-down walk to reach them: it becomes an empty node
    /// whose entry is the reference.
    fn add_page_only_keys(&mut self) {
        for page in &self.pages {
            if let Some(parent) = page.parent {
                self.nodes.entry(page.key).or_insert(Node {
                    offset: 0,
                    byte_size: 0,
                    point_count: 0,
                    page: parent,
                });
            }
        }
    }

    fn check_parents(&self) -> Result<(), CopcError> {
        for &key in self.nodes.keys() {
            if let Some(parent) = key.parent()
                && !self.nodes.contains_key(&parent)
            {
                return Err(CopcError::OrphanNode(key));
            }
        }
        Ok(())
    }

    pub fn pages(&self) -> &[HierarchyPage] {
        &self.pages
    }

    pub fn nodes(&self) -> &BTreeMap<VoxelKey, Node> {
        &self.nodes
    }

    pub fn node(&self, key: VoxelKey) -> Option<&Node> {
        self.nodes.get(&key)
    }

    /// Bytes of all hierarchy pages: what a viewer that needs every entry fetches.
    pub fn total_page_bytes(&self) -> u64 {
        self.pages.iter().map(|p| p.byte_size).sum()
    }

    /// Bytes of all LAZ chunks.
    pub fn total_chunk_bytes(&self) -> u64 {
        self.nodes.values().map(|n| n.byte_size).sum()
    }

    pub fn total_points(&self) -> u64 {
        self.nodes.values().map(|n| u64::from(n.point_count)).sum()
    }

    /// Nodes that have a chunk.
    pub fn chunk_count(&self) -> usize {
        self.nodes.values().filter(|n| n.has_chunk()).count()
    }

    pub fn max_level(&self) -> i32 {
        self.nodes.keys().map(|k| k.level).max().unwrap_or(0)
    }
}

/// One entry as stored.
struct RawEntry {
    key: VoxelKey,
    offset: u64,
    byte_size: i32,
    point_count: i32,
}

impl RawEntry {
    /// `raw` is one 32-byte slice from `chunks_exact`.
    fn parse(raw: &[u8]) -> RawEntry {
        let i32_at = |at: usize| i32::from_le_bytes(array_at(raw, at));
        RawEntry {
            key: VoxelKey {
                level: i32_at(0),
                x: i32_at(4),
                y: i32_at(8),
                z: i32_at(12),
            },
            offset: u64::from_le_bytes(array_at(raw, 16)),
            byte_size: i32_at(24),
            point_count: i32_at(28),
        }
    }
}

fn check_page(
    page: &PendingPage,
    bounds: &Bounds,
    ranges: &mut BTreeMap<u64, u64>,
) -> Result<(), CopcError> {
    let (offset, size) = (page.offset, page.size);
    if size == 0 || !size.is_multiple_of(ENTRY_BYTES) {
        return Err(CopcError::BadPageSize { offset, size });
    }
    let end = offset.saturating_add(size);
    if offset < bounds.hierarchy.start || end > bounds.hierarchy.end {
        return Err(CopcError::PageOutsideHierarchy {
            offset,
            size,
            evlr_start: bounds.hierarchy.start,
            evlr_end: bounds.hierarchy.end,
        });
    }
    if ranges.contains_key(&offset) {
        return Err(CopcError::PageLoop { offset });
    }
    let before = ranges.range(..offset).next_back();
    let after = ranges.range(offset..).next();
    if let Some((&first, _)) = before.filter(|(_, e)| **e > offset) {
        return Err(CopcError::PagesOverlap {
            first,
            second: offset,
        });
    }
    if let Some((&second, _)) = after.filter(|(s, _)| **s < end) {
        return Err(CopcError::PagesOverlap {
            first: offset,
            second,
        });
    }
    ranges.insert(offset, end);
    Ok(())
}

/// An entry with point_count ≥ 0 turned into a node, its chunk checked against the point
/// data.
fn data_node(
    key: VoxelKey,
    entry: &RawEntry,
    count: i32,
    page: usize,
    bounds: &Bounds,
) -> Result<Node, CopcError> {
    let Ok(point_count) = u32::try_from(count) else {
        return Err(CopcError::BadEntry {
            key,
            reason: "point count below -1",
        });
    };
    if point_count == 0 {
        // Writers leave offset/size of empty nodes at 0; whatever is there is never fetched.
        return Ok(Node {
            offset: 0,
            byte_size: 0,
            point_count,
            page,
        });
    }
    let Some(byte_size) = u64::try_from(entry.byte_size).ok().filter(|&s| s > 0) else {
        return Err(CopcError::BadEntry {
            key,
            reason: "chunk with points but no bytes",
        });
    };
    let end = entry.offset.saturating_add(byte_size);
    if entry.offset < bounds.point_data.start || end > bounds.point_data.end {
        return Err(CopcError::ChunkOutsidePointData {
            key,
            offset: entry.offset,
            size: byte_size,
            start: bounds.point_data.start,
            end: bounds.point_data.end,
        });
    }
    Ok(Node {
        offset: entry.offset,
        byte_size,
        point_count,
        page,
    })
}
