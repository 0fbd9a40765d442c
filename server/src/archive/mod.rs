//! The `.cas` archive: one file per model holding the statistical point hierarchy exactly as the
//! server streams it (encoded node records, codebooks, quantization) plus what the tools need
//! (point counts, and optionally the map from nodes back to input points for `eval`). It owns the
//! byte format, its checks and the O(1) tree lookups the server walks a cut with.
//!
//! # Format, version 1 (all integers and floats little-endian)
//!
//! ```text
//! header, 32 bytes
//!   0   magic            8 B   "CAS\0ARCH"
//!   8   format version   u32   1
//!   12  kind             u32   0 statistical, 1 differential
//!   16  section count    u32   ≤ 64
//!   20  header crc32     u32   over bytes 0..20, 24..32 and the section table
//!   24  file length      u64   total bytes; a shorter file is reported as truncated
//! section table, count × 24 bytes
//!   id u32 · crc32 u32 (of the section's bytes) · offset u64 · length u64
//! sections, each starting on an 8-byte boundary (zero padding between them)
//! ```
//!
//! | id | section | contents |
//! |---|---|---|
//! | 1 | model header | input points u64 · nodes u32 · leaves u32 · max depth u32 · record length u32 · leaf size u32 · codec kind u32 (0 SP, 1 DP) · has colour u32 (0/1) · offset 3×f64 · bbox min 3×f32 · bbox max 3×f32 · codebook lengths (σ_p, σ_n, σ_c) 3×u32 · σ_p entries 3×f32 each · σ_n 2×f32 · σ_c 3×f32 |
//! | 2 | topology | first child u32 per node, breadth-first order, 0 for a leaf |
//! | 3 | point counts | input points u32 per node |
//! | 4 | node records | record length × nodes bytes (13, or 17 with colour: `cas_protocol::sp` codec) |
//! | 6 | DP codec parameters (differential only) | `cas_protocol::dp::DpCodecParams::to_bytes`, 24 B: ε, δ, λ_u and explicit-extent log ranges |
//! | 7 | DP build summary (differential, optional) | sampled, simplified, umbilics, enlarged, flipped patches, skipped vertices, degenerate faces 7×u64 · ε, δ 2×f32 · sampling, simplification, tree seconds 3×f64 |
//! | 8 | view hints (optional) | up axis u32: 1 y, 2 z (from the input format: LIDAR and `.bpt` patches are z-up) |
//! | 5 | point map (optional) | u32 per input point: node `i` owns slots `start(i) .. start(i) + count(i)`, where `start(root) = 0`, a first child starts at its parent's start and a second child right after its sibling |
//!
//! A differential archive (kind 1) holds the DP tree of `crate::dp` the same way: codec kind 1,
//! record length 0 (records are 14 or 15 bytes) and empty codebooks in the model header;
//! point counts are the leaf DPs under each node; the node records section is one
//! colour-grouped block (`cas_protocol::dp::group`) of every node's record in breadth-first
//! order, which the reader decodes whole (that check also yields each record's offset), and
//! section 6 is required.
//!
//! Sections 1–4 are required; readers skip ids they do not know, so a later version may add
//! sections without breaking older readers of the same format version. The topology must list
//! the internal nodes' first children as 1, 3, 5, … in index order: siblings are adjacent, every
//! node but the root has one earlier parent, and heap ids ([`NodeId`], root 1) follow from it.
//! The reader derives parents and ids in O(n) and refuses any file whose sections disagree.

pub mod dp_sections;
mod error;
mod layout;
mod model_header;
mod read;
pub(crate) mod stale;
pub mod stats;
pub mod topology;
mod unified_section;
mod write;

use std::fs::File;
use std::path::{Path, PathBuf};

use cas_protocol::msg::UpAxisHint;
use cas_protocol::{ModelCodec, NodeId};

pub use dp_sections::{DpBuildSummary, DpContents};
pub use error::ArchiveError;
pub use layout::{ArchiveKind, FORMAT_VERSION, MAGIC, SectionEntry, section};
pub use model_header::ModelHeader;
pub use stats::ArchiveStats;
pub use unified_section::UnifiedNodes;
pub use write::{ArchiveParts, write_archive};

/// An opened, fully checked archive. Node indices are breadth-first positions (root 0).
#[derive(Debug)]
pub struct Archive {
    path: PathBuf,
    file_bytes: u64,
    sections: Vec<SectionEntry>,
    header: ModelHeader,
    first_child: Vec<u32>,
    parent: Vec<u32>,
    node_ids: Vec<NodeId>,
    point_count: Vec<u32>,
    records: Vec<u8>,
    point_map_entry: Option<SectionEntry>,
    /// Differential archives: the decoded records and their offsets.
    dp: Option<DpContents>,
    up: Option<UpAxisHint>,
    /// Statistical archives built with `--pca unified|hybrid`: their unified nodes.
    unified: Option<UnifiedNodes>,
}

impl Archive {
    /// Opens and checks `path`; the point map, if any, is left on disk.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ArchiveError> {
        read::open(path.as_ref())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn kind(&self) -> ArchiveKind {
        if self.dp.is_some() {
            ArchiveKind::Differential
        } else {
            ArchiveKind::Statistical
        }
    }

    /// The up axis the builder took from the input format, if it knew one.
    pub fn up_hint(&self) -> Option<UpAxisHint> {
        self.up
    }

    /// The unified nodes' correlations, when the archive has any.
    pub fn unified(&self) -> Option<&UnifiedNodes> {
        self.unified.as_ref()
    }

    /// The decoded DPs of a differential archive.
    pub fn dp(&self) -> Option<&DpContents> {
        self.dp.as_ref()
    }

    pub fn header(&self) -> &ModelHeader {
        &self.header
    }

    pub fn codec(&self) -> &ModelCodec {
        &self.header.codec
    }

    pub fn input_points(&self) -> u64 {
        self.header.input_points
    }

    pub fn node_count(&self) -> usize {
        self.first_child.len()
    }

    pub fn leaf_count(&self) -> usize {
        self.header.leaf_count as usize
    }

    pub fn max_depth(&self) -> u32 {
        self.header.max_depth
    }

    /// Bytes per node record; 0 for differential archives (14 or 15 bytes each, see
    /// [`Self::record`]).
    pub fn record_len(&self) -> usize {
        self.header.record_len as usize
    }

    /// Bytes the codebooks take in the model header (f32 entries: 12 per σ_p and σ_c class,
    /// 8 per σ_n class).
    pub fn codebook_bytes(&self) -> u64 {
        let books = &self.header.codec.codebooks;
        (books.sigma_p.len() * 12 + books.sigma_n.len() * 8 + books.sigma_c.len() * 12) as u64
    }

    /// Size of the whole file.
    pub fn file_bytes(&self) -> u64 {
        self.file_bytes
    }

    /// The section table as stored.
    pub fn sections(&self) -> &[SectionEntry] {
        &self.sections
    }

    /// The encoded record of node `index`. Panics on an index ≥ [`Self::node_count`], like
    /// slice indexing: indices come from this archive's own lookups.
    pub fn record(&self, index: usize) -> &[u8] {
        match self.get_record(index) {
            Some(record) => record,
            None => panic!("node index {index} outside the tree"),
        }
    }

    /// The record of node `index`, `None` outside the tree.
    pub fn get_record(&self, index: usize) -> Option<&[u8]> {
        if let Some(dp) = &self.dp {
            let start = *dp.record_offsets.get(index)? as usize;
            let len = usize::from(*dp.record_lens.get(index)?);
            return self.records.get(start..start + len);
        }
        let len = self.record_len();
        self.records
            .get(index.checked_mul(len)?..index.checked_add(1)?.checked_mul(len)?)
    }

    /// All records: node after node (statistical), or one colour-grouped block
    /// (differential).
    pub fn records(&self) -> &[u8] {
        &self.records
    }

    pub fn first_child_array(&self) -> &[u32] {
        &self.first_child
    }

    pub fn point_counts(&self) -> &[u32] {
        &self.point_count
    }

    pub fn point_count(&self, index: usize) -> u32 {
        self.point_count[index]
    }

    pub fn is_leaf(&self, index: usize) -> bool {
        self.first_child[index] == 0
    }

    /// Indices of the two children, `None` for a leaf.
    pub fn children(&self, index: usize) -> Option<[usize; 2]> {
        match self.first_child[index] as usize {
            0 => None,
            fc => Some([fc, fc + 1]),
        }
    }

    /// Index of the parent, `None` for the root.
    pub fn parent(&self, index: usize) -> Option<usize> {
        match self.parent[index] {
            u32::MAX => None,
            p => Some(p as usize),
        }
    }

    pub fn node_id(&self, index: usize) -> NodeId {
        self.node_ids[index]
    }

    /// Depth of node `index` (root 0).
    pub fn depth(&self, index: usize) -> u32 {
        self.node_ids[index].depth().unwrap_or(0)
    }

    /// Index of the node with heap id `id`, if the tree has it (binary search: ids grow with
    /// the breadth-first index).
    pub fn index_of(&self, id: NodeId) -> Option<usize> {
        self.node_ids.binary_search(&id).ok()
    }

    pub fn has_point_map(&self) -> bool {
        self.point_map_entry.is_some()
    }

    /// Bytes of the point-map section (0 without one).
    pub fn point_map_bytes(&self) -> u64 {
        self.point_map_entry.map_or(0, |e| e.length)
    }

    /// Start of each node's slots in the point map.
    pub fn point_starts(&self) -> Vec<u32> {
        topology::point_starts(&self.first_child, &self.point_count)
    }

    /// Reads and checks the point map (a permutation of the input points); `None` when the
    /// archive was written without one.
    pub fn read_point_map(&self) -> Result<Option<Vec<u32>>, ArchiveError> {
        let Some(entry) = self.point_map_entry else {
            return Ok(None);
        };
        let mut file = File::open(&self.path).map_err(|e| ArchiveError::io(&self.path, e))?;
        let bytes = read::read_section(&mut file, &self.path, &entry)?;
        let map = layout::u32_array(&bytes).ok_or_else(|| {
            ArchiveError::malformed(&self.path, "point map", "length is not a multiple of 4")
        })?;
        topology::check_permutation(&map)
            .map_err(|m| ArchiveError::malformed(&self.path, "point map", m))?;
        Ok(Some(map))
    }
}
