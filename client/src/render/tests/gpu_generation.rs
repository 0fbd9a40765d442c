//! The compute pass generates, for every node, the count and the points of the CPU reference
//! (`cas_protocol::generate`), read back and compared per slot.

use cas_protocol::generate::generate_points;
use cas_protocol::view::ViewGeometry;

use super::fixtures::{front_camera, gpu, sheet};
use crate::render::cpu_gen::{node_point_count, node_sample_mode, pack_color};
use crate::render::settings::{RenderSettings, Sampling};

#[test]
fn gpu_points_equal_the_cpu_reference() {
    let Some(mut g) = gpu() else { return };
    let nodes = sheet(40, 11);
    for (id, n) in &nodes {
        g.renderer.nodes().insert(*id, n).expect("insert");
    }
    let camera = front_camera();
    let viewport = [400, 300];
    let settings = RenderSettings {
        sampling: Sampling::Quasi,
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
        for (i, want) in reference.iter().enumerate() {
            let got = points[draw.offset as usize + i];
            assert_eq!(got.slot, slot);
            let dp = (glam::Vec3::from(got.position) - want.position).length() / scale;
            let dn = (glam::Vec3::from(got.normal) - want.normal).length();
            let want_c = pack_color(want.color);
            let dc = (0..3)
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
    assert!(compared > 5_000, "only {compared} points");
    assert_eq!(stats.visible_nodes, Some(visible));
    assert!(max_pos <= 1e-4, "position error {max_pos}");
    assert!(max_normal <= 1e-4, "normal error {max_normal}");
    assert!(max_color <= 1, "colour error {max_color}");
}
