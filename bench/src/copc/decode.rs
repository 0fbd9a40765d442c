//! Decoding the points of one node. Each COPC node is one LAZ chunk (layered LAZ, point
//! formats 6–8), which `las::CopcReader` decompresses given the chunk's offset and point
//! count; we hand it the entry from our own hierarchy and read x, y, z (i32 at bytes 0..12
//! of a record) and, for formats 7 and 8, RGB (u16 at bytes 30..36) from the raw records,
//! scaled with our header's scale and offset. Using `las` here rather than naming the `laz`
//! crate keeps the dependency list as it is; `las::CopcReader` re-reads the header and
//! EVLRs once per decoder, which is why a [`NodeDecoder`] is meant to be reused.

use std::fs::File;
use std::io::{BufReader, Read, Seek};

use glam::DVec3;

use super::error::CopcError;
use super::key::VoxelKey;
use super::read::{CopcFile, array_at};

/// One decoded point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CopcPoint {
    /// World coordinates (m, the file's CRS).
    pub position: DVec3,
    /// 16-bit RGB, where the point format has it (7 and 8).
    pub rgb: Option<[u16; 3]>,
}

/// A LAZ decompressor over one file's bytes, reused across nodes.
pub struct NodeDecoder<'a, R: Read + Seek> {
    reader: las::CopcReader<'a, R>,
}

impl<R: Read + Seek> std::fmt::Debug for NodeDecoder<'_, R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NodeDecoder").finish_non_exhaustive()
    }
}

impl<'a, R: Read + Seek> NodeDecoder<'a, R> {
    /// A decoder over `reader`, which must hold the same bytes the [`CopcFile`] was parsed
    /// from (points are located with that file's hierarchy).
    pub fn new(reader: R) -> Result<Self, CopcError> {
        Ok(NodeDecoder {
            reader: las::CopcReader::new(reader)?,
        })
    }

    /// The points of node `key` of `file`.
    pub fn read(&mut self, file: &CopcFile, key: VoxelKey) -> Result<Vec<CopcPoint>, CopcError> {
        let node = file
            .hierarchy()
            .node(key)
            .filter(|n| n.has_chunk())
            .ok_or(CopcError::NoSuchNode(key))?;
        let bad = |reason| CopcError::BadEntry { key, reason };
        let entry = las::copc::Entry {
            key: las::copc::VoxelKey {
                l: key.level,
                x: key.x,
                y: key.y,
                z: key.z,
            },
            offset: node.offset,
            byte_size: i32::try_from(node.byte_size).map_err(|_| bad("chunk size"))?,
            point_count: i32::try_from(node.point_count).map_err(|_| bad("point count"))?,
        };
        let data = self.reader.read_entry(&entry)?;
        let header = file.header();
        let record_len = usize::from(header.point_record_len);
        let raw = data.raw_bytes();
        let expected = record_len * node.point_count as usize;
        if raw.len() != expected || data.record_len() != record_len {
            return Err(CopcError::DecodedSize {
                key,
                got: raw.len(),
                expected,
            });
        }
        let has_rgb = matches!(header.point_format, 7 | 8);
        let i32_at = |r: &[u8], at| f64::from(i32::from_le_bytes(array_at(r, at)));
        let u16_at = |r: &[u8], at| u16::from_le_bytes(array_at(r, at));
        Ok(raw
            .chunks_exact(record_len)
            .map(|r| CopcPoint {
                position: DVec3::new(i32_at(r, 0), i32_at(r, 4), i32_at(r, 8)) * header.scale
                    + header.offset,
                rgb: has_rgb.then(|| [u16_at(r, 30), u16_at(r, 32), u16_at(r, 34)]),
            })
            .collect())
    }
}

impl CopcFile {
    /// A decoder over the file this was opened from.
    pub fn decoder(&self) -> Result<NodeDecoder<'static, BufReader<File>>, CopcError> {
        let path = self.path().ok_or(CopcError::NoPath)?;
        NodeDecoder::new(BufReader::new(File::open(path)?))
    }

    /// The points of one node, decoded from the file this was opened from. Decoding many
    /// nodes is cheaper through one [`CopcFile::decoder`].
    pub fn read_node_points(&self, key: VoxelKey) -> Result<Vec<CopcPoint>, CopcError> {
        self.decoder()?.read(self, key)
    }
}
