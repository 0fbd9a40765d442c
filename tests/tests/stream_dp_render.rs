//! Differential points streamed and drawn, end to end: the bunny mesh and the teapot patches
//! built into differential archives, served by the cut mirror (every Update through the wire
//! encoding), applied by the client session until the cut converges for a fixed camera, then
//! drawn by the DP renderer from the session's cut. The silhouette must match the original
//! surface rasterised with the same camera (IoU ≥ 0.95), on lavapipe and in software.

#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;
mod dp_support;

use std::sync::Arc;

use cas_client::render::dp::{DpHeadless, DpRenderSettings, DpSoftwareRenderer};
use cas_client::session::ClientSession;
use cas_protocol::msg::{Camera, ServerMsg, View, ViewMode, decode_server, encode_server};
use cas_server::cut::{CutMirror, ServedModel};
use common::{BUNNY_DP, Model, TEAPOT_DP, served};
use dp_support::{DpModel, keep, raster};

const SIZE: [u32; 2] = [256, 256];

/// The Update as a client receives it: encoded and decoded.
fn over_the_wire(update: cas_protocol::msg::Update) -> cas_protocol::msg::Update {
    let bytes = encode_server(&ServerMsg::Update(update)).unwrap();
    match decode_server(&bytes).unwrap() {
        ServerMsg::Update(u) => u,
        other => panic!("{other:?}"),
    }
}

/// Streams `served` for `camera` until the server reports convergence with no ops.
fn converge(served: &Arc<ServedModel>, camera: Camera) -> (ClientSession, usize) {
    let (mut mirror, first) = CutMirror::new(Arc::clone(served));
    let mut session = ClientSession::new(served.info());
    let mut bytes = 0;
    let first = over_the_wire(first);
    bytes += first.payload_bytes();
    session.apply(&first).unwrap();
    for seq in 1..200 {
        let view = View {
            seq,
            camera,
            viewport_px: SIZE,
            mode: ViewMode::ViewDependent,
            budget_bytes: Some(64 * 1024),
        };
        let update = over_the_wire(mirror.apply_view(&view).unwrap());
        bytes += update.payload_bytes();
        session.apply(&update).unwrap();
        if update.converged && update.ops.is_empty() {
            return (session, bytes);
        }
    }
    panic!("no convergence in 200 updates");
}

fn check(model: &Model, surface: Option<&DpModel>) {
    let (Some(served), Some(surface)) = (served(model), surface) else {
        return;
    };
    let camera = surface.camera();
    let (session, bytes) = converge(&served, camera);
    let (dps, colors) = session.cut_dp_arrays();
    let leaves = served.info().input_points as usize;
    let settings = DpRenderSettings::default();
    let reference = raster::rasterize(&surface.surface, &camera, SIZE, &settings.shading);
    let mut software = DpSoftwareRenderer::new(4);
    software.set_dps(&dps, colors.as_deref()).unwrap();
    let (image, _) = software.render(&camera, SIZE, &settings);
    keep(&image, &format!("stream-{}-software.png", model.name));
    let soft_iou = image.silhouette_iou(&reference).unwrap();
    let mut line = format!(
        "{}: cut of {} DPs ({leaves} leaves), {bytes} payload bytes; software IoU {soft_iou:.3}",
        model.name,
        dps.len()
    );
    assert!(soft_iou >= 0.95, "{line}");
    match DpHeadless::new(None) {
        Ok(mut gpu) => {
            gpu.renderer.set_dps(&dps, colors.as_deref()).unwrap();
            let (image, _) = gpu.render_image(&camera, SIZE, &settings).unwrap();
            keep(&image, &format!("stream-{}-gpu.png", model.name));
            let iou = image.silhouette_iou(&reference).unwrap();
            line += &format!(", GPU IoU {iou:.3}");
            assert!(iou >= 0.95, "{line}");
        }
        Err(e) => println!("no GPU adapter, GPU check skipped: {e}"),
    }
    println!("{line}");
    // The camera sees the model whole at 256 px: the cut stops above the leaves somewhere,
    // yet the coarse DPs it draws still cover the silhouette.
    assert!(dps.len() > 100, "{line}");
}

#[test]
fn streamed_bunny_dps_match_the_mesh_silhouette() {
    check(&BUNNY_DP, dp_support::shared_bunny());
}

#[test]
fn streamed_teapot_dps_match_the_patch_silhouette() {
    check(&TEAPOT_DP, dp_support::shared_teapot());
}
