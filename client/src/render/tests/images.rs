//! Images of the same cut from the GPU generation path, the CPU generation path and the
//! software rasteriser agree; the inspection views draw something where the nodes are.

use super::fixtures::{flat_tiles, front_camera, gpu, sheet};
use crate::render::settings::{Generation, RenderMode, RenderSettings, Sampling};
use crate::render::software::SoftwareRenderer;

#[test]
fn gpu_cpu_and_software_paths_agree() {
    let nodes = sheet(60, 5);
    let camera = front_camera();
    let viewport = [320, 240];
    let settings = RenderSettings::default();
    let mut software = SoftwareRenderer::new();
    for (id, n) in &nodes {
        software.nodes().insert(*id, n).expect("insert");
    }
    let (soft, soft_points) = software.render(&camera, viewport, &settings);
    assert!(
        soft.covered_pixels() > 5_000,
        "software covered {}",
        soft.covered_pixels()
    );
    let Some(mut g) = gpu() else { return };
    for (id, n) in &nodes {
        g.renderer.nodes().insert(*id, n).expect("insert");
    }
    let (gpu_image, gpu_stats) = g.render_image(&camera, viewport, &settings).expect("gpu");
    let cpu_settings = RenderSettings {
        generation: Generation::Cpu,
        ..settings
    };
    let (cpu_image, cpu_stats) = g
        .render_image(&camera, viewport, &cpu_settings)
        .expect("cpu");
    assert_eq!(gpu_stats.generated_points, Some(soft_points));
    assert_eq!(cpu_stats.generated_points, Some(soft_points));
    assert_eq!(gpu_stats.uploaded_point_bytes, 0);
    assert_eq!(cpu_stats.uploaded_point_bytes, soft_points * 32);
    let iou_cpu = gpu_image.silhouette_iou(&cpu_image).expect("size");
    let iou_soft = gpu_image.silhouette_iou(&soft).expect("size");
    println!("IoU gpu/cpu {iou_cpu:.4}, gpu/software {iou_soft:.4}");
    assert!(iou_cpu > 0.99, "gpu vs cpu generation {iou_cpu}");
    // Same coverage rule and sample pattern: nearly identical silhouettes.
    assert!(iou_soft >= 0.95, "gpu vs software {iou_soft}");
    // Vertex pulling generates the same points in the vertex shader.
    let pull_settings = RenderSettings {
        generation: Generation::VertexPulling,
        ..settings
    };
    let (pulled, _) = g
        .render_image(&camera, viewport, &pull_settings)
        .expect("pull");
    let iou_pull = gpu_image.silhouette_iou(&pulled).expect("size");
    println!("IoU compute/vertex pulling {iou_pull:.4}");
    assert!(iou_pull > 0.99, "compute vs vertex pulling {iou_pull}");
    // Pseudo-random points differ from frame to frame; quasi points do not.
    let pseudo = |seed| RenderSettings {
        sampling: Sampling::Pseudo,
        seed,
        ..settings
    };
    let (a, _) = g
        .render_image(&camera, viewport, &pseudo(1))
        .expect("pseudo");
    let (b, _) = g
        .render_image(&camera, viewport, &pseudo(2))
        .expect("pseudo");
    let (q, _) = g.render_image(&camera, viewport, &settings).expect("quasi");
    assert_ne!(a.rgba, b.rgba);
    assert_eq!(q.rgba, gpu_image.rgba);
    for mode in RenderMode::ALL {
        let (img, _) = g
            .render_image(&camera, viewport, &RenderSettings { mode, ..settings })
            .expect("mode");
        let iou = img.silhouette_iou(&gpu_image).expect("size");
        println!(
            "{}: {} px, IoU vs points {iou:.3}",
            mode.label(),
            img.covered_pixels()
        );
        assert!(
            img.covered_pixels() > 500,
            "{} drew {} px",
            mode.label(),
            img.covered_pixels()
        );
    }
}

/// Nodes far past Table 3.1's 4 px (a close-up of overlapping flat tiles): with the points
/// `cas_protocol::point_count::point_draw` gives magnified nodes the plane has (almost) no
/// holes, where the table's 4 px count at 1.8 px leaves many, and the GPU compute path, CPU
/// generation, vertex pulling and the software rasteriser still draw the same silhouette.
#[test]
fn magnified_nodes_grow_their_points_on_every_path() {
    let nodes = flat_tiles(30);
    let camera = cas_protocol::msg::Camera {
        eye: [0.1, -0.3, 0.9],
        target: [0.1, 0.0, 0.0],
        ..front_camera()
    };
    let viewport = [400, 300];
    let grown = RenderSettings::default();
    let fixed = RenderSettings {
        grow_magnified_points: false,
        ..grown
    };
    const REACH_PX: u32 = 12;
    let mut software = SoftwareRenderer::new();
    for (id, n) in &nodes {
        software.nodes().insert(*id, n).expect("insert");
    }
    let (soft_fixed, _) = software.render(&camera, viewport, &fixed);
    let (soft, _) = software.render(&camera, viewport, &grown);
    let (before, after) = (
        soft_fixed.hole_fraction(REACH_PX),
        soft.hole_fraction(REACH_PX),
    );
    println!("software holes: fixed 1.8 px {before:.4}, grown {after:.4}");
    assert!(
        before > 0.2,
        "the close-up should show holes at 1.8 px: {before}"
    );
    assert!(after < 0.01, "holes left with grown points: {after}");
    let Some(mut g) = gpu() else { return };
    for (id, n) in &nodes {
        g.renderer.nodes().insert(*id, n).expect("insert");
    }
    let (gpu_fixed, _) = g.render_image(&camera, viewport, &fixed).expect("gpu");
    let (gpu_image, _) = g.render_image(&camera, viewport, &grown).expect("gpu");
    println!(
        "GPU holes: fixed 1.8 px {:.4}, grown {:.4}",
        gpu_fixed.hole_fraction(REACH_PX),
        gpu_image.hole_fraction(REACH_PX)
    );
    assert!(gpu_image.hole_fraction(REACH_PX) < 0.01);
    for generation in [Generation::Cpu, Generation::VertexPulling] {
        let (img, _) = g
            .render_image(
                &camera,
                viewport,
                &RenderSettings {
                    generation,
                    ..grown
                },
            )
            .expect("render");
        let iou = gpu_image.silhouette_iou(&img).expect("size");
        println!("IoU compute/{generation:?} {iou:.4}");
        assert!(iou > 0.99, "compute vs {generation:?} {iou}");
    }
    let iou_soft = gpu_image.silhouette_iou(&soft).expect("size");
    let iou_fixed = gpu_fixed.silhouette_iou(&soft_fixed).expect("size");
    println!("IoU gpu/software grown {iou_soft:.4}, fixed {iou_fixed:.4}");
    assert!(iou_soft >= 0.95, "gpu vs software {iou_soft}");
}

/// Sparse outlier leaves seen close up — a thin line of a few scan points (60 px long, about
/// 2 px wide on screen) and a round one (60 px across) — are drawn as many points inside their
/// Gaussian footprint on the software and GPU paths: the line as a line of base-size points,
/// the disc as hundreds of points none wider than an eighth of it, overhanging the samples by
/// at most half a point (the former rule drew 26 squares of 14 px, flat blocks). Vertex
/// pulling, which draws at most 54 points per node, enlarges them further and is held to the
/// size it draws.
#[test]
fn magnified_stray_leaves_stay_inside_their_footprint() {
    for sigma in [
        glam::Vec3::new(0.05, 0.002, 0.0005),
        glam::Vec3::new(0.025, 0.025, 0.0005),
    ] {
        stray_leaf_stays_inside(sigma);
    }
}

fn stray_leaf_stays_inside(sigma_p: glam::Vec3) {
    use cas_protocol::view::{NodeBounds, ViewGeometry};
    let node = cas_protocol::sp::SpNode {
        mu_p: glam::Vec3::ZERO,
        frame_p: [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z],
        sigma_p,
        frame_n: [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z],
        sigma_n: glam::Vec2::new(0.05, 0.05),
        color: None,
    };
    let camera = cas_protocol::msg::Camera {
        eye: [0.0, 0.0, 1.0],
        target: [0.0; 3],
        ..front_camera()
    };
    let viewport = [400, 300];
    let g = ViewGeometry::new(&camera, viewport);
    let [a1, a2, _] = g.extents_px(&NodeBounds::from_node(&node));
    assert!(a1 > 25.0, "extents {a1} {a2}");
    // The Gaussian's own reach: the quasi samples' largest offset per axis, in σ (a little
    // past γ = 3.5 in the tail of 1,024 samples).
    let reach = |axis: usize| {
        cas_protocol::generate::unit_sample::quasi_table()
            .iter()
            .map(|s| s.position[axis].abs())
            .fold(0.0f32, f32::max)
            / cas_protocol::point_count::GAMMA
    };
    let draw = cas_protocol::point_count::point_draw([a1, a2, 0.0]);
    let point_px = cas_protocol::point_count::POINT_DIAMETER_PX * draw.size_scale;
    assert!(draw.count >= 64, "{draw:?}: a few large points");
    assert!(
        point_px <= a1 / 4.0,
        "{draw:?}: points of {point_px} px on a {a1} px node"
    );
    let (a1, a2) = (a1 * reach(0).max(1.0), a2 * reach(1).max(1.0));
    println!("footprint ±{a1:.1} × ±{a2:.1} px, {draw:?}");
    let check = |image: &crate::render::RenderedImage, path: &str, slack_px: f32| {
        let (cx, cy) = (viewport[0] as f32 / 2.0, viewport[1] as f32 / 2.0);
        let (mut covered, mut outside) = (0, 0);
        for y in 0..image.height {
            for x in 0..image.width {
                let i = (y * image.width + x) as usize;
                if image.rgba[4 * i + 3] < 128 {
                    continue;
                }
                covered += 1;
                let (dx, dy) = ((x as f32 + 0.5 - cx).abs(), (y as f32 + 0.5 - cy).abs());
                // Half a drawn point beyond the samples' bounding box.
                if dx > a1 + slack_px || dy > a2 + slack_px {
                    outside += 1;
                }
            }
        }
        println!("{path}: {covered} px covered, {outside} outside the footprint");
        assert!(covered as f32 > a1, "{path}: only {covered} px drawn");
        assert_eq!(outside, 0, "{path}: drew outside the node's footprint");
    };
    let settings = RenderSettings::default();
    let mut software = SoftwareRenderer::new();
    software
        .nodes()
        .insert(cas_protocol::NodeId(1), &node)
        .expect("insert");
    // Half a drawn point, and half a pixel for the pixel centres.
    let slack_px = 0.5 * point_px + 0.5;
    check(
        &software.render(&camera, viewport, &settings).0,
        "software",
        slack_px,
    );
    let Some(mut gpu) = gpu() else { return };
    gpu.renderer
        .nodes()
        .insert(cas_protocol::NodeId(1), &node)
        .expect("insert");
    for generation in [Generation::Gpu, Generation::Cpu, Generation::VertexPulling] {
        let s = RenderSettings {
            generation,
            ..settings
        };
        // Vertex pulling draws at most PULL_MAX_POINTS per node, of the same total area
        // (pull.wgsl), up to the 8× cap.
        let slack = if generation == Generation::VertexPulling {
            let pulled = cas_shaders::types::PULL_MAX_POINTS.min(draw.count);
            let scale = (draw.size_scale * (draw.count as f32 / pulled as f32).sqrt())
                .min(cas_shaders::types::POINT_SCALE_MAX);
            0.5 * cas_protocol::point_count::POINT_DIAMETER_PX * scale + 0.5
        } else {
            slack_px
        };
        let image = gpu.render_image(&camera, viewport, &s).expect("gpu").0;
        check(&image, &format!("{generation:?}"), slack);
    }
}
