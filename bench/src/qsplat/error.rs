//! Why a `.qs` file was refused: one variant per way the bytes can be wrong, each naming the
//! byte position (from the start of the file) where the reader found it.

use std::path::PathBuf;

/// Why a `.qs` file was refused. Byte positions are from the start of the file.
#[derive(Debug, thiserror::Error)]
pub enum QsError {
    #[error("reading {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("no QSplat magic at byte {at_byte} (found {found:?})")]
    BadMagic { at_byte: usize, found: Vec<u8> },
    #[error("QSplat version {version:?} at byte {at_byte} is not supported (only 11)")]
    UnsupportedVersion { at_byte: usize, version: String },
    #[error(
        "truncated: {what} at byte {at_byte} needs {needed_bytes} bytes, {available_bytes} left"
    )]
    Truncated {
        what: &'static str,
        at_byte: usize,
        needed_bytes: usize,
        available_bytes: usize,
    },
    #[error("fragment at byte {at_byte} declares an impossible length of {length_bytes} bytes")]
    BadFragmentLength { at_byte: usize, length_bytes: i64 },
    #[error("tree fragment at byte {at_byte} has unknown option bits {options:#x}")]
    UnknownOptions { at_byte: usize, options: u32 },
    #[error("header declares {count} leaves, which cannot be")]
    BadLeafCount { count: i32 },
    #[error("root sphere is not a finite sphere of positive radius ({center:?}, {radius})")]
    BadRootSphere { center: [f32; 3], radius: f32 },
    #[error("root has {count} children (1..=4 possible)")]
    RootChildCount { count: i32 },
    #[error("record at byte {at_byte} has sphere code {code}, past the {len}-entry codebook")]
    InvalidSphereCode {
        at_byte: usize,
        code: u16,
        len: usize,
    },
    #[error(
        "node {node} (record at byte {at_byte}) says grandchildren={flagged}, \
         but its children say otherwise"
    )]
    GrandchildrenMismatch {
        node: usize,
        at_byte: usize,
        flagged: bool,
    },
    #[error("record at byte {at_byte} is a leaf that claims grandchildren")]
    LeafWithGrandchildren { at_byte: usize },
    #[error("offset word at byte {at_byte} ({offset_bytes}) points outside the tree")]
    OffsetOutOfRange { at_byte: usize, offset_bytes: i32 },
    #[error(
        "offset word at byte {at_byte} is {offset_bytes}, but the breadth-first layout puts the \
         next child group {expected_bytes} bytes on"
    )]
    BadOffset {
        at_byte: usize,
        offset_bytes: i32,
        expected_bytes: usize,
    },
    #[error("header declares {header} leaves, the tree holds {decoded}")]
    LeafCountMismatch { header: usize, decoded: usize },
    #[error(
        "{count_bytes} unused bytes at byte {at_byte} before the fragment ends (padding is < 4)"
    )]
    UnusedBytes { at_byte: usize, count_bytes: usize },
    #[error("{count_bytes} trailing bytes at byte {at_byte} are not a fragment")]
    TrailingGarbage { at_byte: usize, count_bytes: usize },
    #[error("a second tree fragment at byte {at_byte} (only single-tree files are supported)")]
    MultipleTrees { at_byte: usize },
    #[error("the file holds no tree fragment")]
    NoTree,
}
