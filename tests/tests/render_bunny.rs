//! The bunny streamed from an in-process server until converged, rendered offscreen: its
//! silhouette matches the original vertices splatted with the same camera, and the software
//! rasteriser's image matches the GPU's; close up (leaves past Table 3.1's 4 px) the grown
//! points leave no holes in the surface where fixed 1.8 px points show the background.

mod render_common;

use cas_client::render::orbit::UpAxis;
use cas_client::render::software::SoftwareRenderer;
use cas_client::render::sync::sync_store;
use cas_client::render::{RenderSettings, RenderedImage};
use cas_protocol::msg::Camera;
use render_common::*;

#[test]
fn bunny_silhouette_matches_the_input_and_software_matches_gpu() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    let size = [256, 256];
    let (client, camera) = converged_client(&server, "bunny", None, size, UpAxis::Y);
    let settings = RenderSettings::default();
    let reference = reference_render(&source, &camera, size, 2.5);
    keep(&reference, "bunny-reference.png");
    let mut software = SoftwareRenderer::new();
    sync_store(software.nodes(), client.session().expect("session"));
    let (soft, _) = software.render(&camera, size, &settings);
    keep(&soft, "bunny-software.png");
    let soft_iou = soft.silhouette_iou(&reference).expect("size");
    println!(
        "cut {} nodes; software vs input IoU {soft_iou:.3}",
        client.session().expect("s").cut_len()
    );
    let Some((gpu, stats)) = gpu_render(&client, &camera, size, &settings) else {
        return;
    };
    keep(&gpu, "bunny-gpu.png");
    let iou = gpu.silhouette_iou(&reference).expect("size");
    let gpu_soft = gpu.silhouette_iou(&soft).expect("size");
    println!("{stats:?}\nGPU vs input IoU {iou:.3}, software vs GPU IoU {gpu_soft:.3}");
    assert!(iou >= 0.9, "GPU silhouette IoU {iou}");
    assert!(gpu_soft >= 0.85, "software vs GPU IoU {gpu_soft}");
}

/// Background pixels with surface within this many pixels on all four sides count as holes.
const HOLE_REACH_PX: u32 = 16;
/// Holes a close-up may leave with magnified nodes' points (`point_draw`; share of the pixels
/// inside the silhouette; `bench/tests/hole_free.rs` bounds them against the mesh).
const MAX_HOLES_GROWN: f64 = 0.02;

/// `camera` moved along its view ray to `factor` of its distance from the target.
fn dolly(camera: &Camera, factor: f32) -> Camera {
    let (eye, target) = (
        glam::Vec3::from(camera.eye),
        glam::Vec3::from(camera.target),
    );
    Camera {
        eye: (target + (eye - target) * factor).to_array(),
        ..*camera
    }
}

#[test]
fn bunny_close_up_has_no_holes_with_grown_points() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    let size = [1024, 1024];
    let (mut client, fitted) = converged_client(&server, "bunny", None, size, UpAxis::Y);
    let grown = RenderSettings::default();
    let fixed = RenderSettings {
        grow_magnified_points: false,
        ..grown
    };
    for (name, factor) in [("fitted", 1.0), ("closer", 0.6)] {
        let camera = dolly(&fitted, factor);
        client
            .converge(&camera, size, None, std::time::Duration::from_secs(300))
            .expect("converge");
        let mut software = SoftwareRenderer::new();
        sync_store(software.nodes(), client.session().expect("session"));
        let (soft_fixed, _) = software.render(&camera, size, &fixed);
        let (soft, _) = software.render(&camera, size, &grown);
        keep(&soft_fixed, &format!("bunny-{name}-fixed-software.png"));
        keep(&soft, &format!("bunny-{name}-grown-software.png"));
        let holes = |img: &RenderedImage| img.hole_fraction(HOLE_REACH_PX);
        let (before, after) = (holes(&soft_fixed), holes(&soft));
        println!(
            "{name} (cut {} nodes), software: holes with 1.8 px points {before:.4}, grown {after:.4}",
            client.session().expect("s").cut_len()
        );
        assert!(
            before > 4.0 * after,
            "{name}: growing the points should close most holes ({before} → {after})"
        );
        assert!(after < MAX_HOLES_GROWN, "{name}: software holes {after}");
        let Some((gpu_fixed, _)) = gpu_render(&client, &camera, size, &fixed) else {
            continue;
        };
        let Some((gpu, stats)) = gpu_render(&client, &camera, size, &grown) else {
            continue;
        };
        keep(&gpu, &format!("bunny-{name}-grown-gpu.png"));
        let (gpu_before, gpu_after) = (holes(&gpu_fixed), holes(&gpu));
        let iou = gpu.silhouette_iou(&soft).expect("size");
        println!(
            "{name}, GPU: holes with 1.8 px points {gpu_before:.4}, grown {gpu_after:.4}; \
             software vs GPU IoU {iou:.4}; {stats:?}"
        );
        assert!(gpu_after < MAX_HOLES_GROWN, "{name}: GPU holes {gpu_after}");
        assert!(iou >= 0.95, "{name}: software vs GPU IoU {iou}");
    }
}
