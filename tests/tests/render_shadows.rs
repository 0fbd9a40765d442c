//! Shadows end to end (thesis ch. 7): the bunny streamed with a light, the server's visibility
//! of every cut node received, and the converged cut drawn by the software rasteriser and on
//! the GPU with it. Shadows only darken, they darken a real share of the surface, soft shadows
//! have a penumbra, and both renderers put the shadow in the same place.

#![allow(clippy::unwrap_used)]

mod render_common;

use std::time::Duration;

use cas_client::app::stream::StreamClient;
use cas_client::render::headless::HeadlessGpu;
use cas_client::render::orbit::UpAxis;
use cas_client::render::software::{SoftwareRenderer, shadowed_fraction};
use cas_client::render::sync::sync_store;
use cas_client::render::{NodeStore, RenderSettings, RenderedImage, Shading};
use cas_protocol::msg::{LightRequest, LightSource, ShadowKind};
use glam::Vec3;
use render_common::*;

const SUN: [f32; 3] = [0.4, 1.0, 0.3];

fn settings() -> RenderSettings {
    RenderSettings {
        shading: Shading {
            light_dir_model: Some(Vec3::from(SUN).normalize()),
            ..Shading::default()
        },
        ..RenderSettings::default()
    }
}

/// Every stored node lit, as without shadows.
fn unshadow(store: &mut NodeStore) {
    let ids: Vec<_> = store.iter().map(|(_, s)| s.id).collect();
    for id in ids {
        store.set_visibility(id, 1.0);
    }
}

fn grey(image: &RenderedImage, i: usize) -> i32 {
    let p = &image.rgba[4 * i..4 * i + 4];
    (i32::from(p[0]) + i32::from(p[1]) + i32::from(p[2])) / 3
}

/// The brightest grey in the 3×3 neighbourhood of pixel `i`.
fn neighbourhood_max_grey(image: &RenderedImage, i: usize) -> i32 {
    let (w, h) = (image.width as usize, image.height as usize);
    let (x, y) = (i % w, i / w);
    let mut max = 0;
    for ny in y.saturating_sub(1)..(y + 2).min(h) {
        for nx in x.saturating_sub(1)..(x + 2).min(w) {
            max = max.max(grey(image, ny * w + nx));
        }
    }
    max
}

/// Covered pixels the shadows darkened by more than 20 levels, and how many pixels got
/// brighter. With `tolerate_neighbours`, a pixel counts as brighter only if it is brighter than
/// every pixel around it in the lit image: where two surfels meet at one depth, the GPU's draw
/// order (set by atomic allocation, so it changes from frame to frame) picks which one a pixel
/// shows, and that is not a shadow brightening anything.
fn darkened(
    shadowed: &RenderedImage,
    lit: &RenderedImage,
    tolerate_neighbours: bool,
) -> (Vec<bool>, usize) {
    let n = shadowed.rgba.len() / 4;
    let mut brighter = 0;
    let mask = (0..n)
        .map(|i| {
            let (s, l) = (grey(shadowed, i), grey(lit, i));
            let bound = if tolerate_neighbours {
                neighbourhood_max_grey(lit, i)
            } else {
                l
            };
            if s > bound + 2 {
                brighter += 1;
            }
            shadowed.rgba[4 * i + 3] > 0 && s + 20 < l
        })
        .collect();
    (mask, brighter)
}

fn client_with_light(server: &RenderServer, kind: ShadowKind, angle: f32) -> StreamClient {
    let mut client = StreamClient::connect(&server.url(), "shadow-test").unwrap();
    let info = client.open("bunny").unwrap().clone();
    client.set_light(Some(LightRequest {
        source: LightSource::Directional {
            toward: SUN,
            angular_radius_rad: angle,
        },
        shadows: kind,
    }));
    let camera = fitted_camera(&info, UpAxis::Y);
    client
        .converge(&camera, [256, 256], None, Duration::from_secs(300))
        .unwrap();
    client.wait_shadows(Duration::from_secs(120)).unwrap();
    client
}

#[test]
fn streamed_shadows_darken_the_bunny_alike_in_software_and_on_the_gpu() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    let size = [256, 256];
    let client = client_with_light(&server, ShadowKind::Hard, 0.0);
    let session = client.session().unwrap();
    let camera = fitted_camera(session.info(), UpAxis::Y);
    let settings = settings();

    let mut software = SoftwareRenderer::new();
    sync_store(software.nodes(), session);
    let shadowed_frac = shadowed_fraction(&software.visibility_image(&camera, size, &settings));
    let (shadowed, _) = software.render(&camera, size, &settings);
    unshadow(software.nodes());
    let (lit, _) = software.render(&camera, size, &settings);
    keep(&shadowed, "bunny-shadows-software.png");
    let (mask, brighter) = darkened(&shadowed, &lit, false);
    let covered = shadowed.covered_pixels();
    let dark = mask.iter().filter(|&&d| d).count();
    println!("shadowed fraction {shadowed_frac:.3}; {dark} of {covered} px darkened");
    assert!(
        (0.05..0.6).contains(&shadowed_frac),
        "shadowed fraction {shadowed_frac}"
    );
    assert_eq!(brighter, 0, "shadows only darken");
    assert!(
        dark as f64 > 0.03 * covered as f64,
        "{dark} of {covered} px darkened"
    );

    if let Ok(mut gpu) = HeadlessGpu::new() {
        sync_store(gpu.renderer.nodes(), session);
        let (gpu_shadowed, _) = gpu.render_image(&camera, size, &settings).unwrap();
        unshadow(gpu.renderer.nodes());
        let (gpu_lit, _) = gpu.render_image(&camera, size, &settings).unwrap();
        keep(&gpu_shadowed, "bunny-shadows-gpu.png");
        let (gpu_mask, gpu_brighter) = darkened(&gpu_shadowed, &gpu_lit, true);
        println!("GPU: {gpu_brighter} px brighter than their lit neighbourhood");
        // Multisampled edges resolve a few pixels differently from frame to frame.
        assert!(
            gpu_brighter * 1000 <= covered,
            "GPU: shadows only darken, yet {gpu_brighter} px got brighter"
        );
        let both = mask
            .iter()
            .zip(&gpu_mask)
            .filter(|(a, b)| **a && **b)
            .count();
        let either = mask
            .iter()
            .zip(&gpu_mask)
            .filter(|(a, b)| **a || **b)
            .count();
        let iou = both as f64 / either.max(1) as f64;
        println!("shadow IoU software vs GPU {iou:.3}");
        assert!(iou > 0.8, "software and GPU shadows differ: IoU {iou}");
    } else {
        println!("no GPU adapter; the GPU half is skipped");
    }
}

#[test]
fn soft_shadows_have_a_penumbra() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    let client = client_with_light(&server, ShadowKind::Soft, 0.1);
    let session = client.session().unwrap();
    let values: Vec<f32> = session
        .cut()
        .filter_map(|(id, _)| session.visibility(id))
        .collect();
    assert_eq!(
        values.len(),
        session.cut_len(),
        "every cut node has a value"
    );
    let partial = values.iter().filter(|&&v| v > 0.02 && v < 0.98).count();
    let dark = values.iter().filter(|&&v| v <= 0.02).count();
    println!("{} nodes: {dark} dark, {partial} in penumbra", values.len());
    assert!(
        partial > values.len() / 50,
        "{partial} of {} in penumbra",
        values.len()
    );
    assert!(dark > 0);
}
