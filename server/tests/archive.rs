//! `.cas` archive: round trip, and refusal of corrupt, truncated, other-version and
//! inconsistent files (without panicking).

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod archive_common;

use std::path::{Path, PathBuf};

use archive_common::{patch_u32_with_valid_crcs, sections};
use cas_protocol::quant::ModelKind;
use cas_protocol::{Codebooks, ModelCodec, NodeId, QuantParams};
use cas_server::archive::{Archive, ArchiveError, ArchiveParts, write_archive};

/// A breadth-first tree over `n_points` with uneven splits, and a scrambled point map.
fn synthetic_parts(n_points: u32, color: bool) -> ArchiveParts {
    let mut first_child = Vec::new();
    let mut counts = vec![n_points];
    let mut i = 0;
    while i < counts.len() {
        let c = counts[i];
        if c > 12 {
            let a = (c * 2 / 5 + i as u32 % 3).clamp(1, c - 1);
            first_child.push(counts.len() as u32);
            counts.push(a);
            counts.push(c - a);
        } else {
            first_child.push(0);
        }
        i += 1;
    }
    let record_len = if color { 17 } else { 13 };
    let records = (0..counts.len() * record_len)
        .map(|b| (b * 131 % 251) as u8)
        .collect();
    let point_map = (0..n_points).map(|p| (p * 7919) % n_points).collect();
    ArchiveParts {
        codec: ModelCodec {
            dp: None,
            kind: ModelKind::Statistical,
            quant: QuantParams {
                offset: [637_000.25, 851_000.5, -12.125],
                bbox_min: [-1.5, -2.0, -0.25],
                bbox_max: [1.5, 2.0, 0.25],
            },
            codebooks: Codebooks {
                sigma_p: (0..37).map(|k| [k as f32 + 0.5, 0.25, 0.125]).collect(),
                sigma_n: (0..21).map(|k| [k as f32 * 0.01, 0.001]).collect(),
                sigma_c: if color {
                    (0..5).map(|k| [k as f32 * 0.1, 0.02, 0.01]).collect()
                } else {
                    vec![]
                },
            },
            has_color: color,
        },
        input_points: u64::from(n_points),
        leaf_size: 12,
        first_child,
        point_count: counts,
        records,
        record_len,
        point_map: Some(point_map),
        dp_build: None,
        up: None,
        unified: None,
    }
}

fn write_sample(dir: &Path, parts: &ArchiveParts) -> PathBuf {
    let path = dir.join("sample.cas");
    let bytes = write_archive(&path, parts).unwrap();
    assert_eq!(bytes, std::fs::metadata(&path).unwrap().len());
    path
}

#[test]
fn round_trip_keeps_every_record_count_and_codec() {
    let dir = tempfile::tempdir().unwrap();
    for color in [true, false] {
        let parts = synthetic_parts(5000, color);
        let path = write_sample(dir.path(), &parts);
        let archive = Archive::open(&path).unwrap();
        assert_eq!(archive.codec(), &parts.codec);
        assert_eq!(archive.input_points(), 5000);
        assert_eq!(archive.header().leaf_size, 12);
        assert_eq!(archive.node_count(), parts.first_child.len());
        assert_eq!(archive.record_len(), parts.record_len);
        assert_eq!(archive.first_child_array(), parts.first_child.as_slice());
        assert_eq!(archive.point_counts(), parts.point_count.as_slice());
        assert_eq!(archive.records(), parts.records.as_slice());
        assert_eq!(archive.read_point_map().unwrap(), parts.point_map);
        let leaves = parts.first_child.iter().filter(|&&c| c == 0).count();
        assert_eq!(archive.leaf_count(), leaves);
        let mut max_depth = 0;
        for i in 0..archive.node_count() {
            let len = parts.record_len;
            assert_eq!(archive.record(i), &parts.records[i * len..(i + 1) * len]);
            let id = archive.node_id(i);
            assert_eq!(archive.index_of(id), Some(i));
            assert_eq!(archive.depth(i), id.depth().unwrap());
            max_depth = max_depth.max(archive.depth(i));
            match archive.children(i) {
                Some([a, b]) => {
                    assert_eq!(b, a + 1);
                    assert_eq!((archive.parent(a), archive.parent(b)), (Some(i), Some(i)));
                    assert_eq!(
                        [archive.node_id(a), archive.node_id(b)],
                        id.children().unwrap()
                    );
                }
                None => assert!(archive.is_leaf(i)),
            }
        }
        assert_eq!(archive.max_depth(), max_depth);
        assert_eq!(archive.parent(0), None);
        assert_eq!(archive.index_of(NodeId(0)), None);
        assert_eq!(archive.get_record(archive.node_count()), None);
    }
    // Nothing but the archive is left in the directory: the temporary file was renamed.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("sample.cas")]);
}

#[test]
fn unified_nodes_round_trip_and_separate_archives_have_none() {
    use cas_protocol::generate::unified::UnifiedCoeffs;
    use cas_server::archive::UnifiedNodes;
    let dir = tempfile::tempdir().unwrap();
    for color in [true, false] {
        let mut parts = synthetic_parts(2000, color);
        let plain = Archive::open(write_sample(dir.path(), &parts)).unwrap();
        assert!(plain.unified().is_none());
        let k = UnifiedCoeffs {
            normal: [[0.8, 0.0, 0.0], [0.0, 0.4, 0.0]],
            color: [[0.0, 0.0, -0.6], [0.0; 3], [0.0; 3]],
        };
        parts.unified = Some(UnifiedNodes::new(vec![(0, k), (3, k)]));
        let archive = Archive::open(write_sample(dir.path(), &parts)).unwrap();
        let unified = archive.unified().unwrap();
        assert_eq!(unified.len(), 2);
        let back = unified.get(3).unwrap();
        assert!((back.normal[0][0] - 0.8).abs() < 0.034);
        let want_color = if color { -0.6 } else { 0.0 };
        assert!((back.color[0][2] - want_color).abs() < 0.034, "{back:?}");
        assert!(unified.get(1).is_none());
        // A node outside the tree is refused when the archive is written.
        parts.unified = Some(UnifiedNodes::new(vec![(u32::MAX, k)]));
        let path = dir.path().join("bad.cas");
        let err = write_archive(&path, &parts).unwrap_err().to_string();
        assert!(err.contains("unified"), "{err}");
    }
}

/// The writer runs the reader's value checks: a box a client's camera would overflow on is
/// refused before any file is written.
#[test]
fn writer_refuses_values_a_client_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let mut parts = synthetic_parts(300, false);
    parts.codec.quant.bbox_max = [3e38; 3];
    let path = dir.path().join("huge.cas");
    let err = write_archive(&path, &parts).unwrap_err().to_string();
    assert!(
        err.contains("bounding box") && err.contains("beyond"),
        "{err}"
    );
    assert!(!path.exists());
    let mut parts = synthetic_parts(300, false);
    parts.codec.codebooks.sigma_p[3][1] = f32::NAN;
    let err = write_archive(&path, &parts).unwrap_err().to_string();
    assert!(err.contains("σ_p codebook"), "{err}");
}

#[test]
fn archive_without_point_map_opens() {
    let dir = tempfile::tempdir().unwrap();
    let mut parts = synthetic_parts(300, false);
    parts.point_map = None;
    let archive = Archive::open(write_sample(dir.path(), &parts)).unwrap();
    assert!(!archive.has_point_map());
    assert_eq!(archive.read_point_map().unwrap(), None);
}

#[test]
fn flipped_byte_in_any_section_is_a_checksum_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_sample(dir.path(), &synthetic_parts(2000, true));
    let good = std::fs::read(&path).unwrap();
    let table = sections(&good);
    assert_eq!(
        table.iter().map(|s| s.0).collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5]
    );
    let bad_path = dir.path().join("bad.cas");
    for &(id, offset, length) in &table {
        for at in [offset, offset + length / 2, offset + length - 1] {
            let mut bytes = good.clone();
            bytes[at as usize] ^= 0x10;
            std::fs::write(&bad_path, &bytes).unwrap();
            // Every section is checked at open, the point map too (streamed).
            let err = match Archive::open(&bad_path) {
                Ok(_) => panic!("section {id} byte {at}: corrupt file opened"),
                Err(e) => e,
            };
            assert!(
                matches!(err, ArchiveError::Checksum { .. }),
                "section {id}: {err}"
            );
            let text = err.to_string();
            assert!(
                text.contains("bad.cas") && text.contains("checksum"),
                "{text}"
            );
        }
    }
    // A flipped bit in the section table or header fields is caught by the header crc.
    for at in [16usize, 24, 32, 40, 32 + 24 * 4 + 9] {
        let mut bytes = good.clone();
        bytes[at] ^= 0x01;
        std::fs::write(&bad_path, &bytes).unwrap();
        assert!(Archive::open(&bad_path).is_err(), "header byte {at}");
    }
}

#[test]
fn truncated_copies_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_sample(dir.path(), &synthetic_parts(2000, false));
    let good = std::fs::read(&path).unwrap();
    let mut cuts: Vec<usize> = vec![0, 1, 7, 8, 20, 31, 32, 33, 100];
    for (_, offset, length) in sections(&good) {
        cuts.extend([
            offset as usize - 1,
            offset as usize,
            (offset + length / 2) as usize,
        ]);
    }
    cuts.extend((0..good.len()).step_by(997));
    cuts.push(good.len() - 1);
    let cut_path = dir.path().join("cut.cas");
    for cut in cuts {
        std::fs::write(&cut_path, &good[..cut]).unwrap();
        let err = Archive::open(&cut_path).unwrap_err();
        assert!(
            matches!(
                err,
                ArchiveError::Truncated { .. } | ArchiveError::BadMagic { .. }
            ),
            "cut at {cut}: {err}"
        );
    }
    // Trailing bytes are refused too.
    let mut long = good.clone();
    long.push(0);
    std::fs::write(&cut_path, &long).unwrap();
    assert!(Archive::open(&cut_path).is_err());
}

#[test]
fn wrong_magic_version_or_kind_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_sample(dir.path(), &synthetic_parts(500, false));
    let good = std::fs::read(&path).unwrap();
    let patched = dir.path().join("patched.cas");
    let open_patched = |at: usize, value: &[u8]| {
        let mut bytes = good.clone();
        bytes[at..at + value.len()].copy_from_slice(value);
        std::fs::write(&patched, &bytes).unwrap();
        Archive::open(&patched).unwrap_err()
    };
    let err = open_patched(0, b"PLY\n");
    assert!(matches!(err, ArchiveError::BadMagic { .. }), "{err}");
    let err = open_patched(8, &2u32.to_le_bytes());
    assert!(
        matches!(err, ArchiveError::UnsupportedVersion { found: 2, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("version 2"), "{err}");
    let err = open_patched(12, &7u32.to_le_bytes());
    assert!(
        matches!(err, ArchiveError::UnsupportedKind { found: 7, .. }),
        "{err}"
    );
    std::fs::write(&patched, b"hello").unwrap();
    assert!(matches!(
        Archive::open(&patched),
        Err(ArchiveError::BadMagic { .. })
    ));
}

#[test]
fn inconsistent_topology_or_counts_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let parts = synthetic_parts(800, false);
    let path = write_sample(dir.path(), &parts);
    let good = std::fs::read(&path).unwrap();
    let bad = dir.path().join("bad.cas");
    let n = parts.first_child.len() as u32;
    let fc0 = parts.first_child[0];
    let internal2 = parts
        .first_child
        .iter()
        .position(|&c| c != 0 && c > 1)
        .unwrap();
    // (section, index, value, expected section name in the message)
    let cases = [
        (2, 0, n + 5, "topology"), // child out of range
        (2, 0, 0, "topology"),     // root becomes a leaf: unreachable nodes
        (2, internal2, parts.first_child[internal2] + 2, "topology"), // siblings not adjacent
        (2, 1, 1, "topology"),     // cycle
        (3, 0, 801, "point counts"), // root count ≠ input points
        (
            3,
            fc0 as usize,
            parts.point_count[fc0 as usize] + 1,
            "point counts",
        ), // children ≠ parent
        (5, 3, 3_000, "point map"), // outside the input
        (5, 3, parts.point_map.as_ref().unwrap()[4], "point map"), // duplicate
    ];
    for (section, index, value, name) in cases {
        let mut bytes = good.clone();
        patch_u32_with_valid_crcs(&mut bytes, section, index, value);
        std::fs::write(&bad, &bytes).unwrap();
        let err = match Archive::open(&bad) {
            Ok(archive) => archive.read_point_map().unwrap_err(),
            Err(e) => e,
        };
        assert!(
            matches!(err, ArchiveError::Malformed { .. }),
            "{name}: {err}"
        );
        assert!(err.to_string().contains(name), "{err}");
    }
}

#[test]
fn writer_refuses_inconsistent_parts_and_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("never.cas");
    let mut parts = synthetic_parts(400, false);
    parts.point_count[1] += 1;
    assert!(matches!(
        write_archive(&path, &parts),
        Err(ArchiveError::InvalidContents { .. })
    ));
    let mut parts = synthetic_parts(400, false);
    parts.records.pop();
    assert!(write_archive(&path, &parts).is_err());
    let mut parts = synthetic_parts(400, false);
    parts.record_len = 17;
    assert!(write_archive(&path, &parts).is_err());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn point_map_follows_the_archive_layout_whatever_the_builder_order() {
    // Root (6 points) → node 1 (2 points), node 2 (4 points); the builder stored node 2 first.
    let tree = cas_server::sp::SpTree {
        first_child: vec![1, 0, 0],
        parent: vec![u32::MAX, 0, 0],
        point_count: vec![6, 2, 4],
        point_start: vec![0, 4, 0],
        point_order: vec![3, 5, 0, 1, 4, 2],
        ..Default::default()
    };
    let mut codec = synthetic_parts(10, false).codec;
    codec.has_color = false;
    let parts = ArchiveParts::from_sp_tree(&tree, codec, vec![0; 39], 16, true);
    assert_eq!(parts.point_map, Some(vec![4, 2, 3, 5, 0, 1]));
    let dir = tempfile::tempdir().unwrap();
    let archive = Archive::open(write_sample(dir.path(), &parts)).unwrap();
    assert_eq!(archive.point_starts(), vec![0, 0, 2]);
}
