//! The one error type of the COPC reader. Every way a file's bytes can be wrong is a variant
//! here, so a truncated or corrupted file is reported with the offsets involved instead of
//! panicking or reading out of bounds.

use std::io;

use super::key::VoxelKey;

#[derive(Debug, thiserror::Error)]
pub enum CopcError {
    #[error("I/O: {0}")]
    Io(#[from] io::Error),
    #[error("not a LAS file: magic {0:?}, expected \"LASF\"")]
    BadMagic([u8; 4]),
    #[error("LAS version {major}.{minor}: COPC files are LAS 1.4")]
    UnsupportedVersion { major: u8, minor: u8 },
    #[error("LAS header field {field}: {value}")]
    BadHeader { field: &'static str, value: String },
    #[error("{what} at bytes {offset}..+{len} runs past the end of the {file_len}-byte file")]
    Truncated {
        what: &'static str,
        offset: u64,
        len: u64,
        file_len: u64,
    },
    #[error("no COPC info VLR (user \"copc\", record 1) among the VLRs")]
    MissingCopcInfo,
    #[error("COPC info VLR: {0}")]
    BadCopcInfo(&'static str),
    #[error("no laszip VLR: COPC point data must be LAZ-compressed")]
    MissingLazVlr,
    #[error("no COPC hierarchy EVLR (user \"copc\", record 1000)")]
    MissingHierarchy,
    #[error(
        "hierarchy page at {offset}+{size} B lies outside the hierarchy EVLR data \
         {evlr_start}..{evlr_end}"
    )]
    PageOutsideHierarchy {
        offset: u64,
        size: u64,
        evlr_start: u64,
        evlr_end: u64,
    },
    #[error("hierarchy page at {offset} has {size} B, not a positive multiple of 32")]
    BadPageSize { offset: u64, size: u64 },
    #[error("hierarchy page at {offset} is referenced twice (a page loop)")]
    PageLoop { offset: u64 },
    #[error("hierarchy pages at {first} and {second} overlap")]
    PagesOverlap { first: u64, second: u64 },
    #[error("hierarchy entry {key}: {reason}")]
    BadEntry { key: VoxelKey, reason: &'static str },
    #[error("chunk of node {key} at {offset}+{size} B lies outside the point data {start}..{end}")]
    ChunkOutsidePointData {
        key: VoxelKey,
        offset: u64,
        size: u64,
        start: u64,
        end: u64,
    },
    #[error("node {0} has two entries in the hierarchy")]
    DuplicateNode(VoxelKey),
    #[error("node {0} has no parent node in the hierarchy")]
    OrphanNode(VoxelKey),
    #[error("the hierarchy holds {hierarchy} points, the header says {header}")]
    PointCountMismatch { hierarchy: u64, header: u64 },
    #[error("no node {0} with points in the hierarchy")]
    NoSuchNode(VoxelKey),
    #[error(
        "this CopcFile was parsed from a reader, not opened from a path: decode with a NodeDecoder"
    )]
    NoPath,
    #[error("LAZ decoding: {0}")]
    Laz(#[from] las::Error),
    #[error("node {key} decoded to {got} B of point records, expected {expected} B")]
    DecodedSize {
        key: VoxelKey,
        got: usize,
        expected: usize,
    },
}
