//! Images of the same cut from the GPU generation path, the CPU generation path and the
//! software rasteriser agree; the inspection views draw something where the nodes are.

use super::fixtures::{front_camera, gpu, sheet};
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
