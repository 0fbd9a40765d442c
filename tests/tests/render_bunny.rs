//! The bunny streamed from an in-process server until converged, rendered offscreen: its
//! silhouette matches the original vertices splatted with the same camera, and the software
//! rasteriser's image matches the GPU's.

mod render_common;

use cas_client::app::stream::sync_store;
use cas_client::render::RenderSettings;
use cas_client::render::orbit::UpAxis;
use cas_client::render::software::SoftwareRenderer;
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
