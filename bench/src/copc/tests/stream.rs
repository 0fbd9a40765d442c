//! The Potree-style stream model on both real files and on a two-page copy.

use std::io::Cursor;

use super::super::stream::{CopcStream, POTREE_POINT_BUDGET, front_view};
use super::super::{CopcFile, VoxelKey};
use super::{FILES, bytes, open};
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;

const VIEWPORT: [u32; 2] = [1024, 1024];
const THRESHOLD_PX: f32 = 2.0;

/// Header, root page and root chunk.
fn startup_bytes(file: &CopcFile) -> u64 {
    let root = file.hierarchy().node(VoxelKey::ROOT).expect("root");
    file.header_bytes() + file.hierarchy().pages()[0].byte_size + root.byte_size
}

#[test]
fn far_away_only_the_root_and_closer_costs_more() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let mut previous = u64::MAX;
        for d in [1.5, 4.0, 12.0, 24.0, 48.0] {
            let mut stream = CopcStream::new(&file);
            let up = stream.update(
                &front_view(&file, d, VIEWPORT),
                THRESHOLD_PX,
                POTREE_POINT_BUDGET,
            );
            assert!(up.new_bytes <= previous, "{name} d={d}: farther costs more");
            assert!(up.points_visible <= POTREE_POINT_BUDGET);
            previous = up.new_bytes;
            eprintln!(
                "{name} d={d:>4}: {:>9} B ({} header, {} hierarchy, {} in {} chunks), \
                 {} points visible in {} nodes",
                up.new_bytes,
                up.new_header_bytes,
                up.new_hierarchy_bytes,
                up.new_chunk_bytes,
                up.nodes_fetched,
                up.points_visible,
                up.nodes_visible
            );
        }
        let mut stream = CopcStream::new(&file);
        let up = stream.update(
            &front_view(&file, 48.0, VIEWPORT),
            THRESHOLD_PX,
            POTREE_POINT_BUDGET,
        );
        assert_eq!((up.nodes_fetched, up.nodes_visible), (1, 1), "{name}");
        assert_eq!(up.new_bytes, startup_bytes(&file));
        assert!(stream.held_chunks().all(|k| k == VoxelKey::ROOT));
    }
    eprintln!(
        "(bytes from scratch per view: threshold {THRESHOLD_PX} px, budget {POTREE_POINT_BUDGET})"
    );
}

#[test]
fn looking_away_costs_only_the_startup() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let toward = front_view(&file, 4.0, VIEWPORT);
        let eye = glam::Vec3::from(toward.camera().eye);
        let away = Camera {
            target: (eye - glam::Vec3::Y).to_array(),
            ..*toward.camera()
        };
        let mut stream = CopcStream::new(&file);
        let up = stream.update(&ViewGeometry::new(&away, VIEWPORT), 0.0, u64::MAX);
        assert_eq!(up.new_bytes, startup_bytes(&file), "{name}");
        assert_eq!(
            (up.nodes_fetched, up.nodes_visible, up.points_visible),
            (1, 0, 0)
        );
        assert_eq!(up.new_hierarchy_bytes, file.info().root_hier_size);
    }
}

#[test]
fn a_repeated_view_costs_nothing_and_reset_forgets() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let view = front_view(&file, 1.5, VIEWPORT);
        let mut stream = CopcStream::new(&file);
        let first = stream.update(&view, THRESHOLD_PX, POTREE_POINT_BUDGET);
        let again = stream.update(&view, THRESHOLD_PX, POTREE_POINT_BUDGET);
        assert_eq!((again.new_bytes, again.nodes_fetched), (0, 0), "{name}");
        assert_eq!(
            (again.nodes_visible, again.points_visible),
            (first.nodes_visible, first.points_visible)
        );
        assert_eq!(stream.held_bytes(), first.new_bytes);
        stream.reset();
        assert_eq!(stream.held_bytes(), 0);
        assert_eq!(
            stream.update(&view, THRESHOLD_PX, POTREE_POINT_BUDGET),
            first
        );
    }
}

#[test]
fn threshold_zero_without_a_budget_fetches_every_chunk() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let h = file.hierarchy();
        let mut stream = CopcStream::new(&file);
        let up = stream.update(&front_view(&file, 4.0, VIEWPORT), 0.0, u64::MAX);
        assert_eq!(up.new_chunk_bytes, h.total_chunk_bytes(), "{name}");
        assert_eq!(up.new_hierarchy_bytes, h.total_page_bytes());
        assert_eq!(
            up.new_bytes,
            file.header_bytes() + h.total_page_bytes() + h.total_chunk_bytes()
        );
        assert_eq!(up.nodes_fetched as usize, h.chunk_count());
        assert_eq!(up.nodes_visible as usize, h.nodes().len());
        assert_eq!(up.points_visible, file.header().point_count);
        eprintln!(
            "{name}: file {} B, hierarchy {} B in {} pages, chunks {} B, header+VLRs {} B",
            file.file_len(),
            h.total_page_bytes(),
            h.pages().len(),
            h.total_chunk_bytes(),
            file.header_bytes()
        );
    }
}

#[test]
fn the_point_budget_is_respected() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let view = front_view(&file, 4.0, VIEWPORT);
        let all = file.header().point_count;
        let root = u64::from(
            file.hierarchy()
                .node(VoxelKey::ROOT)
                .expect("root")
                .point_count,
        );
        for budget in [0, root - 1, root, root + 1, all / 2, all - 1] {
            let mut stream = CopcStream::new(&file);
            let up = stream.update(&view, 0.0, budget);
            assert!(
                up.points_visible <= budget,
                "{name}: {} > {budget}",
                up.points_visible
            );
            assert!((up.nodes_fetched as usize) < file.hierarchy().chunk_count());
            if budget < root {
                // The root is still fetched at startup, but not shown.
                assert_eq!((up.nodes_visible, up.new_bytes), (0, startup_bytes(&file)));
            }
        }
    }
}

#[test]
fn a_nearby_view_costs_only_the_difference() {
    for name in FILES {
        let Some(file) = open(name) else { return };
        let a = front_view(&file, 1.5, VIEWPORT);
        // Turned toward +x by a third of the field of view: part of the data leaves the view.
        let shifted =
            glam::Vec3::from(a.camera().target) + glam::Vec3::X * file.local_radius() * 0.6;
        let b = ViewGeometry::new(
            &Camera {
                target: shifted.to_array(),
                ..*a.camera()
            },
            VIEWPORT,
        );
        let from_scratch = |v: &ViewGeometry| {
            let mut s = CopcStream::new(&file);
            s.update(v, 0.5, POTREE_POINT_BUDGET);
            s
        };
        let (sa, sb) = (from_scratch(&a), from_scratch(&b));
        let mut both = CopcStream::new(&file);
        let up_a = both.update(&a, 0.5, POTREE_POINT_BUDGET);
        let up_b = both.update(&b, 0.5, POTREE_POINT_BUDGET);
        let chunk = |k: VoxelKey| file.hierarchy().node(k).expect("held").byte_size;
        let added: u64 = sb
            .held_chunks()
            .filter(|k| !sa.is_chunk_held(*k))
            .map(chunk)
            .sum();
        assert_eq!(up_a.new_bytes, sa.held_bytes(), "{name}");
        assert_eq!(up_b.new_chunk_bytes, added, "{name}");
        assert_eq!(up_b.new_header_bytes, 0);
        assert!(up_b.new_bytes < sb.held_bytes());
    }
}

#[test]
fn a_child_page_is_fetched_only_when_its_subtree_is_needed() {
    let Some(original) = bytes(FILES[0]) else {
        return;
    };
    let moved = VoxelKey {
        level: 1,
        x: 0,
        y: 0,
        z: 0,
    };
    let split = super::corrupt::split_hierarchy(&original, moved);
    let file = CopcFile::parse_from(Cursor::new(&split[..])).expect("split parses");
    let pages = file.hierarchy().pages();
    let mut stream = CopcStream::new(&file);
    let far = stream.update(
        &front_view(&file, 48.0, VIEWPORT),
        THRESHOLD_PX,
        POTREE_POINT_BUDGET,
    );
    assert_eq!(far.new_hierarchy_bytes, pages[0].byte_size);
    assert!(!stream.is_page_held(1));
    let near = stream.update(
        &front_view(&file, 1.5, VIEWPORT),
        THRESHOLD_PX,
        POTREE_POINT_BUDGET,
    );
    assert!(stream.is_chunk_held(moved));
    assert_eq!(near.new_hierarchy_bytes, pages[1].byte_size);
}
