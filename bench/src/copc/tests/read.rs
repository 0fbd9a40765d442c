//! The hierarchy of both real files is complete and consistent.

use super::super::VoxelKey;
use super::{FILES, open};

#[test]
fn point_counts_sum_to_the_header() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        assert_eq!(
            file.hierarchy().total_points(),
            file.header().point_count,
            "{name}"
        );
    }
    let Some(lion) = open(FILES[0]) else { return };
    assert_eq!(lion.header().point_count, 341_989);
    assert_eq!(lion.header().point_format, 7);
    let Some(lone) = open(FILES[1]) else { return };
    assert_eq!(lone.header().point_count, 518_862);
}

#[test]
fn every_non_root_node_has_a_parent() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let nodes = file.hierarchy().nodes();
        assert!(nodes.contains_key(&VoxelKey::ROOT), "{name}");
        for key in nodes.keys() {
            if let Some(parent) = key.parent() {
                assert!(nodes.contains_key(&parent), "{name}: {key} has no parent");
                assert!(parent.children().contains(key));
            }
        }
    }
}

#[test]
fn chunks_lie_in_the_point_data_and_do_not_overlap() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let mut ranges: Vec<_> = file
            .hierarchy()
            .nodes()
            .values()
            .filter(|n| n.has_chunk())
            .map(|n| n.chunk_range())
            .collect();
        ranges.sort_by_key(|r| r.start);
        let point_data = u64::from(file.header().offset_to_point_data);
        for r in &ranges {
            assert!(
                r.start >= point_data && r.end <= file.header().evlr_offset,
                "{name}"
            );
            assert!(r.end <= file.file_len());
        }
        for pair in ranges.windows(2) {
            assert!(pair[0].end <= pair[1].start, "{name}: {pair:?} overlap");
        }
        // The pages lie after the chunks and the two never share a byte.
        let last_chunk_end = ranges.last().map_or(0, |r| r.end);
        for page in file.hierarchy().pages() {
            assert!(page.offset >= last_chunk_end);
        }
    }
}

#[test]
fn the_root_page_is_the_info_vlrs() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let pages = file.hierarchy().pages();
        let root = pages.first().expect("a root page");
        assert_eq!(root.offset, file.info().root_hier_offset, "{name}");
        assert_eq!(root.byte_size, file.info().root_hier_size, "{name}");
        assert_eq!(root.key, VoxelKey::ROOT);
        assert_eq!(root.parent, None);
        // Every entry read is in some page: entries × 32 = page bytes, less nothing.
        let entries = file.hierarchy().nodes().len() as u64 + pages.len() as u64 - 1;
        assert_eq!(entries * 32, file.hierarchy().total_page_bytes(), "{name}");
    }
}

#[test]
fn local_frame_holds_the_data() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let h = file.header();
        let (lo, hi) = (file.to_local(h.min), file.to_local(h.max));
        // The header's box lies inside the root cube, which the local frame centres.
        let half = file.info().halfsize as f32 * 1.0001;
        assert!(
            lo.cmpge(glam::Vec3::splat(-half)).all() && hi.cmple(glam::Vec3::splat(half)).all()
        );
        assert!(((lo + hi) * 0.5 - file.local_center()).length() < 1e-3);
        assert!((file.local_radius() - (hi - lo).length() * 0.5).abs() < 1e-3);
        let root = file.node_cube(VoxelKey::ROOT);
        assert!(root.center.length() < 1e-6);
        assert!((root.half_side as f64 - file.info().halfsize).abs() < 1e-4);
    }
}

#[test]
fn voxel_keys_navigate() {
    let key = VoxelKey {
        level: 2,
        x: 3,
        y: 1,
        z: 2,
    };
    assert_eq!(
        key.parent(),
        Some(VoxelKey {
            level: 1,
            x: 1,
            y: 0,
            z: 1
        })
    );
    assert_eq!(VoxelKey::ROOT.parent(), None);
    for child in key.children() {
        assert_eq!(child.parent(), Some(key));
        assert!(key.contains(child) && child.is_valid());
    }
    assert!(VoxelKey::ROOT.contains(key));
    assert!(!key.contains(VoxelKey::ROOT));
    assert!(
        !VoxelKey {
            level: 1,
            x: 2,
            y: 0,
            z: 0
        }
        .is_valid()
    );
    assert!(
        !VoxelKey {
            level: -1,
            x: 0,
            y: 0,
            z: 0
        }
        .is_valid()
    );
    assert_eq!(key.to_string(), "2-3-1-2");
}
