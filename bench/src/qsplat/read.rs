//! Parser for QSplat 1.0 `.qs` files (version 11), written from the format description in
//! `shared/data/peers/qsplat/README.md` and checked against the original reader's behaviour.
//!
//! A file is a run of fragments: optional comment fragments (20-byte header, text) and one
//! tree fragment (40-byte header, then the groups in breadth-first order). Every node is
//! decoded relative to its parent's decoded sphere, and every offset word is checked against
//! the position the breadth-first layout gives, so a file that would send the original viewer
//! to the wrong bytes is rejected here. Nothing in the input can make the parser panic: every
//! read is bounds-checked and every inconsistency is a [`QsError`]. A second tree fragment is
//! refused ([`QsError::MultipleTrees`]); the files we measure are single-tree.

use std::path::Path;

use super::error::QsError;

use super::model::{HEADER_BYTES, OFFSET_WORD_BYTES, QsModel, QsNode};
use super::{normal_code, sphere_code};

const MAGIC: &[u8; 6] = b"QSplat";
const VERSION: &[u8; 2] = b"11";
const COMMENT_HEADER_BYTES: usize = 20;
const OPTION_COLOR: u32 = 1;
const OPTION_COMMENT: u32 = 2;

impl QsModel {
    /// Reads and parses a `.qs` file.
    pub fn open(path: impl AsRef<Path>) -> Result<QsModel, QsError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| QsError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        QsModel::parse(&bytes)
    }

    /// Parses a whole `.qs` file held in memory.
    pub fn parse(bytes: &[u8]) -> Result<QsModel, QsError> {
        let mut comments = Vec::new();
        let mut tree: Option<QsModel> = None;
        let mut pos = 0;
        while pos < bytes.len() {
            let rest = &bytes[pos..];
            if tree.is_some() && !rest.starts_with(MAGIC) {
                // After the tree only whole fragments may follow.
                return Err(QsError::TrailingGarbage {
                    at_byte: pos,
                    count_bytes: rest.len(),
                });
            }
            let fragment = fragment_at(bytes, pos)?;
            let options = be_u32(fragment, 16, pos, "fragment options")?;
            if options & OPTION_COMMENT != 0 {
                comments.push(comment_text(&fragment[COMMENT_HEADER_BYTES..]));
            } else if tree.is_some() {
                return Err(QsError::MultipleTrees { at_byte: pos });
            } else {
                tree = Some(parse_tree(fragment, pos, options)?);
            }
            pos += fragment.len();
        }
        let mut model = tree.ok_or(QsError::NoTree)?;
        model.file_bytes = bytes.len();
        model.comments = comments;
        Ok(model)
    }
}

/// The fragment starting at `pos`, its magic and declared length checked.
fn fragment_at(bytes: &[u8], pos: usize) -> Result<&[u8], QsError> {
    let rest = &bytes[pos..];
    let magic = take(rest, 0, 8, pos, "fragment magic")?;
    if !magic.starts_with(MAGIC) {
        return Err(QsError::BadMagic {
            at_byte: pos,
            found: magic.to_vec(),
        });
    }
    if &magic[6..8] != VERSION {
        return Err(QsError::UnsupportedVersion {
            at_byte: pos,
            version: String::from_utf8_lossy(&magic[6..8]).into_owned(),
        });
    }
    let length = be_i32(rest, 8, pos, "fragment length")?;
    let bad = || QsError::BadFragmentLength {
        at_byte: pos,
        length_bytes: i64::from(length),
    };
    let length = usize::try_from(length).map_err(|_| bad())?;
    if length < COMMENT_HEADER_BYTES || length % 4 != 0 {
        return Err(bad());
    }
    take(rest, 0, length, pos, "fragment")
}

fn comment_text(body: &[u8]) -> String {
    // The writer zero-pads the text to a multiple of 4.
    let end = body.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    String::from_utf8_lossy(&body[..end]).into_owned()
}

/// Decodes one tree fragment (`frag` starts at file byte `base`).
fn parse_tree(frag: &[u8], base: usize, options: u32) -> Result<QsModel, QsError> {
    if frag.len() < HEADER_BYTES {
        return Err(QsError::BadFragmentLength {
            at_byte: base,
            length_bytes: frag.len() as i64,
        });
    }
    if options & !OPTION_COLOR != 0 {
        return Err(QsError::UnknownOptions {
            at_byte: base,
            options,
        });
    }
    let has_color = options & OPTION_COLOR != 0;
    let record_bytes = if has_color { 6 } else { 4 };
    let leaves = be_i32(frag, 12, base, "leaf count")?;
    let leaves = usize::try_from(leaves).map_err(|_| QsError::BadLeafCount { count: leaves })?;
    let float = |at| be_u32(frag, at, base, "root sphere").map(f32::from_bits);
    let center = [float(20)?, float(24)?, float(28)?];
    let radius = float(32)?;
    if !(center.iter().all(|c| c.is_finite()) && radius.is_finite() && radius > 0.0) {
        return Err(QsError::BadRootSphere { center, radius });
    }
    let root_children = be_i32(frag, 36, base, "root child count")?;
    let root_count = u8::try_from(root_children)
        .ok()
        .filter(|c| (1..=4).contains(c))
        .ok_or(QsError::RootChildCount {
            count: root_children,
        })?;

    let mut nodes = vec![QsNode {
        center,
        radius,
        normal: [0.0, 0.0, 1.0],
        cone_code: normal_code::CONE_NEVER_CULL,
        color: None,
        first_child: 0,
        child_count: root_count,
        depth: 0,
        group_bytes: 0,
        group_at_byte: 0,
        // The viewer always reads an offset word at the root group (byte 40).
        group_has_offset: true,
    }];
    // (group position in `frag`, the node that owns it, the offset word's value)
    let mut offsets: Vec<(usize, usize, i32)> = Vec::new();
    let mut cursor = HEADER_BYTES;
    let mut i = 0;
    // Breadth first: the groups lie in the order of their owners, which are appended to
    // `nodes` in the same order, so walking `nodes` walks the file.
    while i < nodes.len() {
        let parent = nodes[i];
        if parent.is_leaf() {
            i += 1;
            continue;
        }
        let group_at = cursor;
        if parent.group_has_offset {
            offsets.push((group_at, i, be_i32(frag, cursor, base, "offset word")?));
            cursor += OFFSET_WORD_BYTES;
        }
        let first_child = nodes.len();
        let mut any_grandchildren = false;
        for _ in 0..parent.child_count {
            let record = take(frag, cursor, record_bytes, base, "node record")?;
            let child = decode_record(record, &parent, base + cursor)?;
            any_grandchildren |= !child.is_leaf();
            nodes.push(child);
            cursor += record_bytes;
        }
        if any_grandchildren != parent.group_has_offset {
            return Err(QsError::GrandchildrenMismatch {
                node: i,
                at_byte: base + group_at,
                flagged: parent.group_has_offset,
            });
        }
        let node = &mut nodes[i];
        node.first_child = first_child as u32;
        node.group_at_byte = (base + group_at) as u32;
        node.group_bytes = (cursor - group_at) as u32;
        i += 1;
    }
    check_offsets(&nodes, &offsets, base, cursor)?;
    let padding = frag.len() - cursor;
    if padding >= 4 {
        return Err(QsError::UnusedBytes {
            at_byte: base + cursor,
            count_bytes: padding,
        });
    }
    let decoded = nodes.iter().filter(|n| n.is_leaf()).count();
    if decoded != leaves {
        return Err(QsError::LeafCountMismatch {
            header: leaves,
            decoded,
        });
    }
    Ok(QsModel {
        nodes,
        has_color,
        file_bytes: 0,
        fragment_at_byte: base,
        fragment_bytes: frag.len(),
        padding_bytes: padding,
        comments: Vec::new(),
    })
}

/// One record, decoded against its parent's decoded sphere.
fn decode_record(record: &[u8], parent: &QsNode, at_byte: usize) -> Result<QsNode, QsError> {
    let sphere_word = u16::from_be_bytes([record[0], record[1]]);
    let code = sphere_word >> 3;
    let (center, radius) = sphere_code::decode(code, parent.center, parent.radius).ok_or(
        QsError::InvalidSphereCode {
            at_byte,
            code,
            len: sphere_code::CODEBOOK_LEN,
        },
    )?;
    // Bits 0-1: k + 1 children (0 = leaf, one child never happens); bit 2: grandchildren.
    let child_code = record[1] & 3;
    let child_count = if child_code == 0 { 0 } else { child_code + 1 };
    let group_has_offset = record[1] & 4 != 0;
    if child_count == 0 && group_has_offset {
        return Err(QsError::LeafWithGrandchildren { at_byte });
    }
    let normal_word = u16::from_be_bytes([record[2], record[3]]);
    let color = record.get(4..6).map(|c| rgb565(c[0], c[1]));
    Ok(QsNode {
        center,
        radius,
        normal: normal_code::decode(normal_word >> 2),
        cone_code: (normal_word & 3) as u8,
        color,
        first_child: 0,
        child_count,
        depth: parent.depth + 1,
        group_bytes: 0,
        group_at_byte: 0,
        group_has_offset,
    })
}

/// RGB 565 with the top bits repeated into the low bits, as the original table does.
fn rgb565(hi: u8, lo: u8) -> [u8; 3] {
    let r5 = hi >> 3;
    let g6 = ((hi & 7) << 3) | (lo >> 5);
    let b5 = lo & 31;
    [
        (r5 << 3) | (r5 >> 2),
        (g6 << 2) | (g6 >> 4),
        (b5 << 3) | (b5 >> 2),
    ]
}

/// Each offset word must lead from its own group to the group of the first child that has
/// children, which is where breadth-first order put it.
fn check_offsets(
    nodes: &[QsNode],
    offsets: &[(usize, usize, i32)],
    base: usize,
    tree_end: usize,
) -> Result<(), QsError> {
    for &(group_at, owner, offset_bytes) in offsets {
        // The target must lie past the group itself (groups only point forward) and inside
        // the tree.
        let own_end = group_at as i64 + nodes.get(owner).map_or(0, |n| i64::from(n.group_bytes));
        let target = group_at as i64 + i64::from(offset_bytes);
        if target < own_end || target >= tree_end as i64 {
            return Err(QsError::OffsetOutOfRange {
                at_byte: base + group_at,
                offset_bytes,
            });
        }
        // The mismatch check guarantees an interior child exists; stay typed regardless.
        let expected = nodes[owner]
            .children()
            .filter_map(|c| nodes.get(c))
            .find(|c| !c.is_leaf())
            .and_then(|c| (c.group_at_byte as usize).checked_sub(base + group_at));
        if expected != Some(offset_bytes as usize) {
            return Err(QsError::BadOffset {
                at_byte: base + group_at,
                offset_bytes,
                expected_bytes: expected.unwrap_or(0),
            });
        }
    }
    Ok(())
}

fn take<'a>(
    bytes: &'a [u8],
    at: usize,
    len: usize,
    base: usize,
    what: &'static str,
) -> Result<&'a [u8], QsError> {
    at.checked_add(len)
        .and_then(|end| bytes.get(at..end))
        .ok_or(QsError::Truncated {
            what,
            at_byte: base + at,
            needed_bytes: len,
            available_bytes: bytes.len().saturating_sub(at),
        })
}

fn be_u32(bytes: &[u8], at: usize, base: usize, what: &'static str) -> Result<u32, QsError> {
    let b = take(bytes, at, 4, base, what)?;
    Ok(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
}

fn be_i32(bytes: &[u8], at: usize, base: usize, what: &'static str) -> Result<i32, QsError> {
    be_u32(bytes, at, base, what).map(|v| v as i32)
}

#[cfg(test)]
mod tests {
    use super::rgb565;

    #[test]
    fn rgb565_repeats_the_top_bits() {
        // R5 = 31, G6 = 63, B5 = 31 → white; zero → black.
        assert_eq!(rgb565(0xff, 0xff), [255, 255, 255]);
        assert_eq!(rgb565(0, 0), [0, 0, 0]);
        // 153 grey: R5 = 19, G6 = 38, B5 = 19 → byte 4 = 19 << 3 | 38 >> 3, byte 5 = (38 & 7) << 5 | 19.
        assert_eq!(rgb565(156, 211), [156, 154, 156]);
        // Pure green: G6 = 63 only.
        assert_eq!(rgb565(0x07, 0xe0), [0, 255, 0]);
    }
}
