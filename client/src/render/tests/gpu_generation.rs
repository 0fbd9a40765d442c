//! The compute pass generates, for every node, the count and the points of the CPU reference
//! (`cas_protocol::generate`), read back and compared per slot, the grown counts of
//! magnified nodes and the point-size scale in the fourth colour byte included.

use cas_protocol::generate::generate_points;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;

use super::fixtures::{front_camera, gpu, sheet};
use cas_protocol::point_count::{MAX_MAGNIFIED_POINTS, MAX_POINTS_PER_NODE};

use crate::render::cpu_gen::{node_draw, node_sample_mode, pack_color};
use crate::render::settings::{RenderSettings, Sampling};

#[test]
fn gpu_points_equal_the_cpu_reference() {
    let largest = compare_with_reference(front_camera(), true);
    println!("largest node {largest:?}");
}

/// Close enough that most nodes exceed Table 3.1's 4 px: the compute pass grows their counts
/// as the CPU path does; closer still, past the quasi table, both store the same point-size
/// scale in every point's fourth colour byte.
#[test]
fn gpu_magnified_nodes_equal_the_cpu_reference() {
    let close = Camera {
        eye: [0.1, -0.1, 0.7],
        target: [0.1, 0.0, 0.0],
        ..front_camera()
    };
    let Some((count, scale)) = compare_with_reference(close, true) else {
        return;
    };
    assert!(
        count > MAX_POINTS_PER_NODE,
        "close camera gave {count} points only"
    );
    println!("close camera: largest node {count} points at scale {scale}");
    let closer = Camera {
        eye: [0.1, -0.1, 0.25],
        ..close
    };
    let (count, scale) = compare_with_reference(closer, true).unwrap_or_default();
    assert_eq!(count, MAX_MAGNIFIED_POINTS);
    assert!(scale > 1.2, "closer camera gave scale {scale} only");
    // Switched off, every node keeps the table's count at the base size on both sides.
    let (count, scale) = compare_with_reference(closer, false).unwrap_or_default();
    assert!(
        count <= MAX_POINTS_PER_NODE && scale <= 1.0,
        "table points gave {count}, {scale}"
    );
}

/// Renders the sheet with `camera` and compares every generated point against the CPU
/// reference; returns the largest count and point-size scale the CPU side gives a visible
/// node (`None` without a GPU).
fn compare_with_reference(camera: Camera, grow_magnified_points: bool) -> Option<(u32, f32)> {
    let mut g = gpu()?;
    let nodes = sheet(40, 11);
    for (id, n) in &nodes {
        g.renderer.nodes().insert(*id, n).expect("insert");
    }
    let viewport = [400, 300];
    let settings = RenderSettings {
        sampling: Sampling::Quasi,
        grow_magnified_points,
        ..Default::default()
    };
    let (_, stats) = g
        .render_image(&camera, viewport, &settings)
        .expect("render");
    let (draws, points) = g.renderer.read_generated().expect("read back");
    let geometry = ViewGeometry::new(&camera, viewport);
    let store = g.renderer.store();
    let (mut compared, mut max_pos, mut max_normal, mut max_color) = (0usize, 0f32, 0f32, 0u32);
    let mut reference = Vec::new();
    let mut visible = 0;
    let mut largest = (0u32, 0f32);
    for (slot, stored) in store.iter() {
        let want_draw = node_draw(&geometry, stored, &settings);
        let count = want_draw.map_or(0, |d| d.count);
        let size_scale = want_draw.map_or(1.0, |d| d.size_scale);
        let draw = draws[slot as usize];
        assert_eq!(draw.count, count, "count of slot {slot}");
        visible += u64::from(count > 0);
        reference.clear();
        generate_points(
            &stored.node,
            count,
            node_sample_mode(&settings, stored),
            &mut reference,
        );
        let scale = stored.node.mu_p.length() + stored.node.sigma_p.x;
        if count > 0 {
            largest = (largest.0.max(count), largest.1.max(size_scale));
        }
        for (i, want) in reference.iter().enumerate() {
            let got = points[draw.offset as usize + i];
            assert_eq!(got.slot, slot);
            let dp = (glam::Vec3::from(got.position) - want.position).length() / scale;
            let dn = (glam::Vec3::from(got.normal) - want.normal).length();
            let want_c = pack_color(want.color, size_scale);
            // RGB and the point-size byte alike.
            let dc = (0..4)
                .map(|k| ((got.color >> (8 * k)) & 255).abs_diff((want_c >> (8 * k)) & 255))
                .max()
                .unwrap_or(0);
            max_pos = max_pos.max(dp);
            max_normal = max_normal.max(dn);
            max_color = max_color.max(dc);
            compared += 1;
        }
    }
    println!(
        "compared {compared} points: max rel position {max_pos:e}, max normal {max_normal:e}, max colour {max_color}/255"
    );
    assert!(compared > 1_000, "only {compared} points");
    assert_eq!(stats.visible_nodes, Some(visible));
    assert!(max_pos <= 1e-4, "position error {max_pos}");
    assert!(max_normal <= 1e-4, "normal error {max_normal}");
    assert!(max_color <= 1, "colour error {max_color}");
    Some(largest)
}
