//! The streaming session end to end without sockets: a server cut mirror and a client session
//! exchange Updates in memory over real archives (bunny, lion-takanawa), along approach, orbit
//! and retreat paths, view-dependent, budgeted and on-demand, and across a Resume.

// Test helpers outside #[test] functions fail loudly too.
#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::collections::HashSet;
use std::sync::Arc;

use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::session::ClientSession;
use cas_protocol::NodeId;
use cas_protocol::msg::{Camera, ClientMsg, DeltaOp, ViewMode};
use cas_protocol::view::ViewGeometry;
use cas_server::cut::{CutMirror, ServedModel};
use common::{BUNNY, BUNNY_DP, LION, Model, check_update, sequence, served, view};

/// Streams `model` along approach/orbit/retreat; returns the largest cut seen.
fn stream(model: &Model, served: &Arc<ServedModel>, mode: ViewMode, budget: Option<u32>) -> usize {
    let (mut mirror, first) = CutMirror::new(Arc::clone(served));
    let mut session = ClientSession::new(served.info());
    session.apply(&first).unwrap();
    let mut largest = 0;
    let mut not_converged = 0;
    let mut payload = 0;
    for (i, camera) in sequence(model, served, 12).into_iter().enumerate() {
        let v = view(i as u32 + 1, camera, mode, budget);
        let update = mirror.apply_view(&v).unwrap();
        session.apply(&update).unwrap();
        check_update(&mirror, &session, &update, &v);
        largest = largest.max(mirror.cut_len());
        not_converged += usize::from(!update.converged);
        payload += update.payload_bytes();
    }
    println!(
        "{} {mode:?} budget {budget:?}: {} nodes, largest cut {largest}, {payload} payload bytes, \
         {not_converged} updates stopped by the budget",
        model.name,
        served.node_count()
    );
    if budget.is_none() {
        assert_eq!(not_converged, 0);
    }
    largest
}

#[test]
fn bunny_view_dependent_in_memory() {
    let Some(served) = served(&BUNNY) else { return };
    let largest = stream(&BUNNY, &served, ViewMode::ViewDependent, None);
    assert!(
        largest > 1000,
        "close views should refine deep, largest cut {largest}"
    );
}

#[test]
fn lion_view_dependent_in_memory() {
    let Some(served) = served(&LION) else { return };
    let largest = stream(&LION, &served, ViewMode::ViewDependent, None);
    assert!(largest > 1000, "largest cut {largest}");
}

#[test]
fn lion_budgeted_updates_keep_the_budget() {
    let Some(served) = served(&LION) else { return };
    stream(&LION, &served, ViewMode::ViewDependent, Some(8 * 1024));
}

#[test]
fn bunny_on_demand_touches_only_the_window() {
    let Some(served) = served(&BUNNY) else { return };
    let window_px = [300, 200, 256, 256];
    let mode = ViewMode::OnDemand { window_px };
    let (mut mirror, first) = CutMirror::new(Arc::clone(&served));
    let mut session = ClientSession::new(served.info());
    session.apply(&first).unwrap();
    for (i, camera) in sequence(&BUNNY, &served, 6).into_iter().enumerate() {
        let v = view(i as u32 + 1, camera, mode, None);
        let g = ViewGeometry::new(&v.camera, v.viewport_px);
        let touches = |id: NodeId| {
            g.sphere_touches_window(served.bounds(served.index_of(id).unwrap()), window_px)
        };
        let before: Vec<NodeId> = mirror.cut_ids().collect();
        let update = mirror.apply_view(&v).unwrap();
        for op in &update.ops {
            match op {
                DeltaOp::Split { node, .. } => {
                    assert!(touches(*node), "split {node:?} outside the window")
                }
                DeltaOp::Merge { node, .. } => {
                    let [a, b] = node.children().unwrap();
                    assert!(
                        touches(a) && touches(b),
                        "merge into {node:?} outside the window"
                    );
                }
                DeltaOp::Root { .. } => panic!("root in a view update"),
            }
        }
        let after: HashSet<NodeId> = mirror.cut_ids().collect();
        assert!(
            before
                .iter()
                .filter(|id| !touches(**id))
                .all(|id| after.contains(id))
        );
        session.apply(&update).unwrap();
        check_update(&mirror, &session, &update, &v);
    }
}

#[test]
fn resume_rebuilds_the_mirror_with_no_payload() {
    let Some(served) = served(&BUNNY) else { return };
    let (mut mirror, first) = CutMirror::new(Arc::clone(&served));
    let mut session = ClientSession::new(served.info());
    session.apply(&first).unwrap();
    let cameras = sequence(&BUNNY, &served, 6);
    for (i, camera) in cameras.iter().take(6).enumerate() {
        let update = mirror
            .apply_view(&view(i as u32 + 1, *camera, ViewMode::ViewDependent, None))
            .unwrap();
        session.apply(&update).unwrap();
    }
    // The connection drops; a new mirror is built from what the client names.
    drop(mirror);
    let Some(ClientMsg::Resume { model, cut, hollow }) = session.resume_request() else {
        panic!("not a resume")
    };
    assert_eq!(model, "bunny");
    assert!(
        !hollow.is_empty(),
        "the first Update elides the inner records"
    );
    let held_before = session.held_len();
    let (mut resumed, update) = CutMirror::resume(Arc::clone(&served), &cut, &hollow).unwrap();
    assert_eq!(update.payload_bytes(), 0);
    let stats = session.apply(&update).unwrap();
    assert_eq!((stats.payload_bytes, session.held_len()), (0, held_before));
    // And streaming goes on from there, never re-sending a held node, then backs away to
    // the whole model, so merges reach the ancestors held without records.
    let far = far_camera(&served);
    let path = cameras.iter().skip(6).chain(std::iter::once(&far));
    let mut merged_records = 0;
    for (i, camera) in path.enumerate() {
        let v = view(100 + i as u32, *camera, ViewMode::ViewDependent, None);
        let update = resumed.apply_view(&v).unwrap();
        for op in &update.ops {
            match op {
                DeltaOp::Split { node, .. } => {
                    for c in node.children().unwrap() {
                        assert!(session.record(c).is_none(), "{c:?} re-sent while held");
                    }
                }
                DeltaOp::Merge {
                    node,
                    record: Some(_),
                } => {
                    assert!(
                        session.record(*node).is_none(),
                        "{node:?} re-sent while held"
                    );
                    merged_records += 1;
                }
                _ => {}
            }
        }
        session.apply(&update).unwrap();
        check_update(&resumed, &session, &update, &v);
    }
    assert!(merged_records > 0, "no merge reached a hollow ancestor");
    let mirrored: HashSet<NodeId> = resumed.hollow_ids().collect();
    let Some(ClientMsg::Resume { hollow, .. }) = session.resume_request() else {
        panic!("not a resume")
    };
    assert_eq!(mirrored, hollow.into_iter().collect(), "hollow sets agree");
}

/// A camera far enough away that the whole model shrinks to a few pixels.
fn far_camera(served: &ServedModel) -> Camera {
    let b = served.bounds(0);
    let c = b.center;
    let r = b.gamma_sigma_p.x;
    Camera {
        eye: [c.x, c.y, c.z + 400.0 * r],
        target: c.to_array(),
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.01 * r,
        far: 1000.0 * r,
    }
}

/// The server skips cut nodes whose verdict the camera motion cannot have changed; the Updates
/// must be exactly those of a pass that tests every node, on real trees along slow (0.5° per
/// update) and fast (3°) orbits, an approach with a wobbling target and a budget.
fn coherent_equals_full(model: &Model, served: &Arc<ServedModel>) {
    let frame = ModelFrame::of(&served.info());
    let axis = model.axis;
    let mut cameras: Vec<Camera> = Vec::new();
    for spec in [
        format!("orbit:1.6,720{axis}"),
        format!("orbit:2.5,120{axis}"),
        format!("approach:4,1.2,60{axis}"),
    ] {
        let path = CameraPath::parse(&spec).unwrap();
        cameras.extend(path.cameras(&frame).take(90));
    }
    let (mut coherent, _) = CutMirror::new(Arc::clone(served));
    let (mut full, _) = CutMirror::new(Arc::clone(served));
    full.set_full_pass(true);
    let (mut tested, mut cut) = (0usize, 0usize);
    for (i, mut camera) in cameras.into_iter().enumerate() {
        if i >= 180 {
            // Wobble the target on the approach: rotation and translation at once.
            let w = 0.02 * (i as f32 * 0.7).sin();
            camera.target = [camera.target[0] + w, camera.target[1] - w, camera.target[2]];
        }
        let budget = (i >= 200 && i % 4 == 0).then_some(4096);
        let v = view(i as u32 + 1, camera, ViewMode::ViewDependent, budget);
        let a = coherent.apply_view(&v).unwrap();
        let b = full.apply_view(&v).unwrap();
        assert_eq!(
            a, b,
            "{}: update {i} differs from the full pass",
            model.name
        );
        if i > 0 && i < 90 {
            tested += coherent.last_tested();
            cut += full.cut_len();
        }
    }
    println!(
        "{}: slow orbit tested {tested} of {cut} cut nodes ({:.1} %)",
        model.name,
        100.0 * tested as f64 / cut as f64
    );
    assert!(tested * 2 < cut, "the slow orbit should skip most nodes");
}

#[test]
fn bunny_coherent_pass_equals_the_full_pass() {
    let Some(served) = served(&BUNNY) else { return };
    coherent_equals_full(&BUNNY, &served);
}

#[test]
fn lion_coherent_pass_equals_the_full_pass() {
    let Some(served) = served(&LION) else { return };
    coherent_equals_full(&LION, &served);
}

#[test]
fn bunny_dp_coherent_pass_equals_the_full_pass() {
    let Some(served) = served(&BUNNY_DP) else {
        return;
    };
    coherent_equals_full(&BUNNY_DP, &served);
}
