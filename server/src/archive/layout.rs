//! Fixed byte layout of the archive frame: the 32-byte file header, the section table and the
//! little-endian readers both use. Kept apart from the section contents so the frame can be
//! checked (magic, version, length, checksums) before any section is trusted.

/// First 8 bytes of every archive.
pub const MAGIC: [u8; 8] = *b"CAS\0ARCH";
/// The only format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;
pub const HEADER_BYTES: usize = 32;
pub const TABLE_ENTRY_BYTES: usize = 24;
/// Sections start on this boundary, so a reader may map them as aligned arrays.
pub const SECTION_ALIGN: u64 = 8;
/// More sections than this means a corrupt count, not a real file.
pub const MAX_SECTIONS: u32 = 64;

/// What the node records are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArchiveKind {
    /// Statistical point hierarchy (13/17-byte nodes).
    Statistical,
    /// Differential points (13 B + rectangle bytes per node, colour per group).
    Differential,
}

impl ArchiveKind {
    pub fn code(self) -> u32 {
        match self {
            Self::Statistical => 0,
            Self::Differential => 1,
        }
    }

    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Statistical),
            1 => Some(Self::Differential),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Statistical => "statistical",
            Self::Differential => "differential",
        }
    }
}

/// Section ids. Unknown ids are skipped by readers, so later versions may add sections.
pub mod section {
    pub const MODEL_HEADER: u32 = 1;
    pub const TOPOLOGY: u32 = 2;
    pub const POINT_COUNTS: u32 = 3;
    pub const NODE_RECORDS: u32 = 4;
    pub const POINT_MAP: u32 = 5;
    pub const DP_CODEC: u32 = 6;
    pub const DP_BUILD: u32 = 7;
    pub const VIEW_HINTS: u32 = 8;
    pub const UNIFIED: u32 = 9;

    /// Human name of a section id, for messages and `inspect`.
    pub fn name(id: u32) -> &'static str {
        match id {
            MODEL_HEADER => "model header",
            TOPOLOGY => "topology",
            POINT_COUNTS => "point counts",
            NODE_RECORDS => "node records",
            POINT_MAP => "point map",
            DP_CODEC => "DP codec parameters",
            DP_BUILD => "DP build summary",
            VIEW_HINTS => "view hints",
            UNIFIED => "unified correlations",
            _ => "unknown",
        }
    }
}

/// One row of the section table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SectionEntry {
    pub id: u32,
    pub crc32: u32,
    pub offset: u64,
    pub length: u64,
}

impl SectionEntry {
    pub fn name(&self) -> &'static str {
        section::name(self.id)
    }

    pub fn to_bytes(self) -> [u8; TABLE_ENTRY_BYTES] {
        let mut out = [0u8; TABLE_ENTRY_BYTES];
        out[0..4].copy_from_slice(&self.id.to_le_bytes());
        out[4..8].copy_from_slice(&self.crc32.to_le_bytes());
        out[8..16].copy_from_slice(&self.offset.to_le_bytes());
        out[16..24].copy_from_slice(&self.length.to_le_bytes());
        out
    }

    pub fn from_bytes(bytes: &[u8]) -> Option<Self> {
        let mut r = ByteReader::new(bytes);
        Some(Self {
            id: r.u32()?,
            crc32: r.u32()?,
            offset: r.u64()?,
            length: r.u64()?,
        })
    }
}

/// The 32-byte file header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileHeader {
    pub version: u32,
    pub kind_code: u32,
    pub section_count: u32,
    /// crc32 over header bytes 0..20 and 24..32 followed by the section table.
    pub header_crc: u32,
    pub file_bytes: u64,
}

impl FileHeader {
    pub fn to_bytes(self) -> [u8; HEADER_BYTES] {
        let mut out = [0u8; HEADER_BYTES];
        out[0..8].copy_from_slice(&MAGIC);
        out[8..12].copy_from_slice(&self.version.to_le_bytes());
        out[12..16].copy_from_slice(&self.kind_code.to_le_bytes());
        out[16..20].copy_from_slice(&self.section_count.to_le_bytes());
        out[20..24].copy_from_slice(&self.header_crc.to_le_bytes());
        out[24..32].copy_from_slice(&self.file_bytes.to_le_bytes());
        out
    }

    /// Parses the fields after the magic (the caller checks the magic first).
    pub fn from_bytes(bytes: &[u8; HEADER_BYTES]) -> Option<Self> {
        let mut r = ByteReader::new(&bytes[8..]);
        Some(Self {
            version: r.u32()?,
            kind_code: r.u32()?,
            section_count: r.u32()?,
            header_crc: r.u32()?,
            file_bytes: r.u64()?,
        })
    }

    pub fn table_bytes(&self) -> u64 {
        u64::from(self.section_count) * TABLE_ENTRY_BYTES as u64
    }
}

/// crc32 that protects the header fields and the table (everything but the crc field itself).
pub fn header_crc(header: &[u8; HEADER_BYTES], table: &[u8]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(&header[0..20]);
    hasher.update(&header[24..32]);
    hasher.update(table);
    hasher.finalize()
}

pub fn align_up(offset: u64) -> u64 {
    offset.div_ceil(SECTION_ALIGN) * SECTION_ALIGN
}

/// Little-endian cursor that reports running out of bytes as `None` instead of panicking.
#[derive(Debug)]
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> ByteReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    pub fn position(&self) -> usize {
        self.pos
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let end = self.pos.checked_add(N)?;
        let slice = self.bytes.get(self.pos..end)?;
        self.pos = end;
        slice.try_into().ok()
    }

    pub fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }

    pub fn u64(&mut self) -> Option<u64> {
        self.take().map(u64::from_le_bytes)
    }

    pub fn f32(&mut self) -> Option<f32> {
        self.take().map(f32::from_le_bytes)
    }

    pub fn f64(&mut self) -> Option<f64> {
        self.take().map(f64::from_le_bytes)
    }
}

/// Decodes a little-endian u32 array; `None` when the length is not a multiple of 4.
pub fn u32_array(bytes: &[u8]) -> Option<Vec<u32>> {
    if !bytes.len().is_multiple_of(4) {
        return None;
    }
    Some(
        bytes
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

/// Section 8's up-axis code: 1 y, 2 z.
pub fn up_code(up: cas_protocol::msg::UpAxisHint) -> u32 {
    match up {
        cas_protocol::msg::UpAxisHint::Y => 1,
        cas_protocol::msg::UpAxisHint::Z => 2,
    }
}

pub fn up_from_code(code: u32) -> Option<cas_protocol::msg::UpAxisHint> {
    match code {
        1 => Some(cas_protocol::msg::UpAxisHint::Y),
        2 => Some(cas_protocol::msg::UpAxisHint::Z),
        _ => None,
    }
}
