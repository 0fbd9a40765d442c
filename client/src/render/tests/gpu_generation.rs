//! The compute pass generates, for every node, the count and the points of the CPU reference
//! (`cas_protocol::generate`), read back and compared per slot, the point-size scale in the
//! fourth colour byte included.

use cas_protocol::generate::generate_points;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;

use super::fixtures::{front_camera, gpu, sheet};
use crate::render::cpu_gen::{
    node_point_count, node_point_size_scale, node_sample_mode, pack_color,
};
use crate::render::settings::{RenderSettings, Sampling};

#[test]
fn gpu_points_equal_the_cpu_reference() {
    let largest = compare_with_reference(front_camera(), true);
    println!("largest point-size scale {largest}");
}

/// Close enough that most nodes exceed Table 3.1's 4 px: the compute pass stores the same
/// point-size scale in every point's fourth colour byte as the CPU path.
#[test]
fn gpu_point_size_scales_equal_the_cpu_reference() {
    let camera = Camera {
        eye: [0.1, -0.1, 0.7],
        target: [0.1, 0.0, 0.0],
        ..front_camera()
    };
    let largest = compare_with_reference(camera, true);
    println!("largest point-size scale {largest}");
    if largest > 0.0 {
        assert!(largest > 2.0, "close camera gave scale {largest} only");
    }
    // Switched off, every point is at the base size on both sides.
    let fixed = compare_with_reference(camera, false);
    assert!(fixed <= 1.0, "fixed point size gave scale {fixed}");
}

/// Renders the sheet with `camera` and compares every generated point against the CPU
/// reference; returns the largest point-size scale the CPU side gives a visible node (0
/// without a GPU).
fn compare_with_reference(camera: Camera, grow_magnified_points: bool) -> f32 {
    let Some(mut g) = gpu() else { return 0.0 };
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
    let mut largest = 0f32;
    for (slot, stored) in store.iter() {
        let count = node_point_count(&geometry, &stored.bounds, settings.backface_cull);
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
        let size_scale = node_point_size_scale(&geometry, &stored.bounds, &settings);
        if count > 0 {
            largest = largest.max(size_scale);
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
    largest
}
