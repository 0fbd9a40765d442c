//! Truncated and corrupted copies of lion-takanawa, parsed from memory: every one is an
//! error (or, for a byte the reader never checks, a consistent file), never a panic. Also the
//! multi-page hierarchy helper the stream tests use, since both real files have one page.

use std::io::Cursor;

use super::super::VoxelKey;
use super::super::{CopcError, CopcFile};
use super::{FILES, bytes};

/// Where PDAL puts the COPC info VLR's payload: first VLR, right after the 375-byte header.
const INFO_AT: usize = 375 + 54;

fn parse(buf: &[u8]) -> Result<CopcFile, CopcError> {
    CopcFile::parse_from(Cursor::new(buf))
}

fn entry(key: VoxelKey, offset: u64, byte_size: u64, count: i32) -> Vec<u8> {
    let mut e = Vec::with_capacity(32);
    for v in [key.level, key.x, key.y, key.z] {
        e.extend(v.to_le_bytes());
    }
    e.extend(offset.to_le_bytes());
    e.extend((byte_size as i32).to_le_bytes());
    e.extend(count.to_le_bytes());
    e
}

fn set_u64(buf: &mut [u8], at: usize, v: u64) {
    buf[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

/// `original` rewritten with `moved`'s subtree in a second hierarchy page after the root
/// page, referenced from it by a −1 entry. PDAL writes the hierarchy EVLR last, so its
/// payload is rebuilt at the end of the file.
pub(super) fn split_hierarchy(original: &[u8], moved: VoxelKey) -> Vec<u8> {
    let file = parse(original).expect("original parses");
    let payload = file.info().root_hier_offset as usize;
    assert_eq!(file.hierarchy().pages().len(), 1);
    assert_eq!(
        payload as u64 + file.info().root_hier_size,
        original.len() as u64
    );
    let nodes = file.hierarchy().nodes();
    let (inside, outside): (Vec<_>, Vec<_>) = nodes.iter().partition(|(k, _)| moved.contains(**k));
    let root_size = (outside.len() + 1) * 32;
    let mut out = original[..payload].to_vec();
    for (k, n) in &outside {
        out.extend(entry(**k, n.offset, n.byte_size, n.point_count as i32));
    }
    let child_at = (payload + root_size) as u64;
    out.extend(entry(moved, child_at, inside.len() as u64 * 32, -1));
    for (k, n) in &inside {
        out.extend(entry(**k, n.offset, n.byte_size, n.point_count as i32));
    }
    let evlr = file.header().evlr_offset as usize;
    let evlr_len = (out.len() - payload) as u64;
    set_u64(&mut out, evlr + 20, evlr_len);
    set_u64(&mut out, INFO_AT + 48, root_size as u64);
    out
}

#[test]
fn a_split_hierarchy_reads_as_two_pages() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let moved = VoxelKey {
        level: 1,
        x: 0,
        y: 0,
        z: 0,
    };
    let split = split_hierarchy(&original, moved);
    let (a, b) = (
        parse(&original).expect("original"),
        parse(&split).expect("split"),
    );
    assert_eq!(a.hierarchy().nodes().len(), b.hierarchy().nodes().len());
    for (key, node) in a.hierarchy().nodes() {
        let other = b.hierarchy().node(*key).expect("same keys");
        assert_eq!(other.chunk_range(), node.chunk_range());
        assert_eq!(other.point_count, node.point_count);
        assert_eq!(other.page, usize::from(moved.contains(*key)), "{key}");
    }
    let pages = b.hierarchy().pages();
    assert_eq!(pages.len(), 2);
    assert_eq!(
        (pages[1].key, pages[1].parent, pages[1].byte_size),
        (moved, Some(0), 32)
    );
    // One more entry than before: the reference.
    assert_eq!(
        b.hierarchy().total_page_bytes(),
        a.hierarchy().total_page_bytes() + 32
    );
}

#[test]
fn truncated_copies_are_errors() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let len = original.len();
    let file = parse(&original).expect("original");
    let evlr = file.header().evlr_offset as usize;
    for cut in [
        0,
        3,
        100,
        374,
        375,
        400,
        600,
        941,
        5000,
        len / 2,
        evlr,
        evlr + 59,
        evlr + 60,
    ]
    .into_iter()
    .chain([len - 33, len - 32, len - 1])
    {
        let result = parse(&original[..cut]);
        assert!(result.is_err(), "cut at {cut} parsed");
        if cut < 375 {
            assert!(
                matches!(result, Err(CopcError::Truncated { .. })),
                "{cut}: {result:?}"
            );
        }
    }
}

/// One corruption of a file's bytes.
type Edit = Box<dyn FnOnce(&mut Vec<u8>)>;
/// A named corruption and the error it must give.
type Case = (&'static str, Edit, fn(&CopcError) -> bool);

/// `original` with `edit` applied, parsed.
fn edited(original: &[u8], edit: impl FnOnce(&mut Vec<u8>)) -> Result<CopcFile, CopcError> {
    let mut buf = original.to_vec();
    edit(&mut buf);
    parse(&buf)
}

#[test]
fn corrupted_fields_are_typed_errors() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let file = parse(&original).expect("original");
    let (root_at, len) = (file.info().root_hier_offset as usize, original.len() as u64);
    // Entry 1 of the root page, (1,0,0,0) in lion-takanawa.
    let e1 = root_at + 32;
    let cases: Vec<Case> = vec![
        ("magic", Box::new(|b| b[0] = b'X'), |e| {
            matches!(e, CopcError::BadMagic(_))
        }),
        ("version", Box::new(|b| b[25] = 2), |e| {
            matches!(e, CopcError::UnsupportedVersion { .. })
        }),
        ("format", Box::new(|b| b[104] = 0x83), |e| {
            matches!(e, CopcError::BadHeader { .. })
        }),
        ("copc id", Box::new(|b| b[377] = b'C'), |e| {
            matches!(e, CopcError::MissingCopcInfo)
        }),
        (
            "laszip id",
            Box::new(|b| b[INFO_AT + 160 + 2] = b'L'),
            |e| matches!(e, CopcError::MissingLazVlr),
        ),
        (
            "halfsize",
            Box::new(|b| set_u64(b, INFO_AT + 24, (-1f64).to_bits())),
            |e| matches!(e, CopcError::BadCopcInfo(_)),
        ),
        (
            "page size",
            Box::new(|b| set_u64(b, INFO_AT + 48, 100)),
            |e| matches!(e, CopcError::BadPageSize { .. }),
        ),
        (
            "page offset",
            Box::new(move |b| set_u64(b, INFO_AT + 40, len)),
            |e| matches!(e, CopcError::PageOutsideHierarchy { .. }),
        ),
        (
            "page in chunks",
            Box::new(|b| set_u64(b, INFO_AT + 40, 1000)),
            |e| matches!(e, CopcError::PageOutsideHierarchy { .. }),
        ),
        (
            "chunk offset",
            Box::new(move |b| set_u64(b, e1 + 16, len - 10)),
            |e| matches!(e, CopcError::ChunkOutsidePointData { .. }),
        ),
        ("count", Box::new(move |b| b[e1 + 28] ^= 1), |e| {
            matches!(e, CopcError::PointCountMismatch { .. })
        }),
        (
            "count -2",
            Box::new(move |b| b[e1 + 28..e1 + 32].copy_from_slice(&(-2i32).to_le_bytes())),
            |e| matches!(e, CopcError::BadEntry { .. }),
        ),
        ("key grid", Box::new(move |b| b[e1 + 4] = 9), |e| {
            matches!(e, CopcError::BadEntry { .. })
        }),
        (
            "duplicate",
            Box::new(move |b| b.copy_within(e1..e1 + 16, e1 + 32)),
            |e| matches!(e, CopcError::DuplicateNode(_)),
        ),
        ("orphan", Box::new(move |b| b[e1] = 2), |e| {
            matches!(e, CopcError::OrphanNode(_))
        }),
        (
            "loop",
            Box::new(move |b| {
                b[e1 + 16..e1 + 32]
                    .copy_from_slice(&entry(VoxelKey::ROOT, root_at as u64, 288, -1)[16..]);
            }),
            |e| matches!(e, CopcError::PageLoop { .. }),
        ),
    ];
    for (name, edit, expected) in cases {
        let result = edited(&original, edit);
        match &result {
            Err(e) if expected(e) => {}
            other => panic!("{name}: got {other:?}"),
        }
    }
}

#[test]
fn split_page_references_are_checked() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let split = split_hierarchy(
        &original,
        VoxelKey {
            level: 1,
            x: 1,
            y: 1,
            z: 0,
        },
    );
    let file = parse(&split).expect("split");
    let root = file.hierarchy().pages()[0];
    // The reference is the root page's last entry.
    let reference = (root.offset + root.byte_size) as usize - 32;
    let point_at = |offset: u64, size: u64| {
        move |b: &mut Vec<u8>| {
            b[reference + 16..reference + 24].copy_from_slice(&offset.to_le_bytes());
            b[reference + 24..reference + 28].copy_from_slice(&(size as i32).to_le_bytes());
        }
    };
    let result = edited(&split, point_at(root.offset, root.byte_size));
    assert!(
        matches!(result, Err(CopcError::PageLoop { .. })),
        "{result:?}"
    );
    let result = edited(&split, point_at(root.offset + 32, 32));
    assert!(
        matches!(result, Err(CopcError::PagesOverlap { .. })),
        "{result:?}"
    );
    let result = edited(&split, point_at(root.offset + root.byte_size + 32, 32));
    assert!(
        matches!(result, Err(CopcError::PageOutsideHierarchy { .. })),
        "{result:?}"
    );
    let result = edited(&split, point_at(root.offset + root.byte_size, 40));
    assert!(
        matches!(result, Err(CopcError::BadPageSize { .. })),
        "{result:?}"
    );
}

/// A tiny xorshift, so the fuzz cases are the same on every run.
fn next(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

#[test]
fn random_byte_corruption_never_panics() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let split = split_hierarchy(
        &original,
        VoxelKey {
            level: 1,
            x: 0,
            y: 1,
            z: 0,
        },
    );
    let mut state = 0x9e37_79b9_7f4a_7c15;
    for base in [original, split] {
        let file = parse(&base).expect("base parses");
        // The bytes the reader looks at: header and VLRs, then the EVLR header and pages.
        let head = file.header().offset_to_point_data as usize;
        let tail = file.header().evlr_offset as usize;
        let mut buf = base.clone();
        let (mut ok, mut err) = (0, 0);
        for _ in 0..3000 {
            let r = next(&mut state);
            let at = if r.is_multiple_of(2) {
                (r >> 8) as usize % head
            } else {
                tail + (r >> 8) as usize % (buf.len() - tail)
            };
            let old = buf[at];
            buf[at] = (r >> 40) as u8;
            let cut = if r.is_multiple_of(7) {
                (r >> 20) as usize % buf.len()
            } else {
                buf.len()
            };
            match parse(&buf[..cut]) {
                Ok(f) => {
                    ok += 1;
                    assert_eq!(f.hierarchy().total_points(), f.header().point_count);
                }
                Err(_) => err += 1,
            }
            buf[at] = old;
        }
        assert!(err > 0 && ok + err == 3000, "{ok} ok, {err} errors");
    }
}
