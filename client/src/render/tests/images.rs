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
/// grown by `point_size_scale` the plane has (almost) no holes, where fixed 1.8 px points leave many,
/// and the GPU compute path, CPU generation, vertex pulling and the software rasteriser
/// still draw the same silhouette.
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
