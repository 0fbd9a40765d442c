//! The pass as a whole: its memory follows the cut, and the coherent pass (which skips nodes
//! a camera step cannot change, with or without its look-ahead) gives the full pass's Updates.

use super::*;

#[test]
fn memory_is_bounded_by_the_cut() {
    let model = model();
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    mirror
        .apply_view(&view(1, camera([0.0, 0.0, 0.6], [0.0; 3])))
        .unwrap();
    let per_node = mirror.memory_bytes() / mirror.cut_len().max(1);
    assert!(per_node < 200, "{per_node} bytes per cut node");
}

/// A large first update (and a large cut the client then zooms out of) leaves no large
/// buffers behind.
#[test]
fn memory_follows_the_cut_down() {
    let model = Arc::new(plane_model("large plane", 18, 16).unwrap());
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    let mut near = view(1, camera([0.0, 0.0, 1.2], [0.0; 3]));
    near.viewport_px = [4096, 4096];
    let close = mirror.apply_view(&near).unwrap();
    assert!(close.ops.len() > 100_000, "{} ops", close.ops.len());
    let large_cut = mirror.cut_len();
    // Cut entries, the ancestors held without records (a hash set: at most 12 bytes each),
    // plus the trimmed buffers' floor.
    // Five u32 buffers; the hollow set keeps 1024 places (at most 2048 buckets of 5 bytes).
    let floor = 16_384 * (12 * 2 + 12 + 4 * 5 + 8) + 2048 * 5;
    let hollow = mirror.hollow_ids().count();
    assert!(hollow > large_cut / 2, "{hollow} hollow of {large_cut}");
    assert!(
        mirror.memory_bytes() < 2 * 12 * large_cut + 12 * hollow + floor,
        "{} bytes for a cut of {large_cut}",
        mirror.memory_bytes()
    );
    mirror
        .apply_view(&view(2, camera([0.0, 0.0, 40.0], [0.0; 3])))
        .unwrap();
    assert!(mirror.cut_len() * 50 < large_cut, "{}", mirror.cut_len());
    assert!(
        mirror.memory_bytes() < floor + 4096,
        "{} bytes after zooming out to {} nodes",
        mirror.memory_bytes(),
        mirror.cut_len()
    );
}

/// Skipping nodes a camera step cannot change gives the Updates a full pass gives: along slow
/// and fast orbits, a jittered approach, projection changes, budgets and an on-demand window in
/// between. And it does skip: small steps test a fraction of the cut.
#[test]
fn coherent_pass_equals_the_full_pass() {
    let model = model();
    assert!(!model.culling_outgrows_cache());
    assert_coherent_equals_full(model);
}

/// The same with a model whose culling data is large enough for the pass to ask for it ahead
/// (a hint that must change nothing).
#[test]
fn coherent_pass_with_look_ahead_equals_the_full_pass() {
    let model = Arc::new(plane_model("large plane", 18, 16).unwrap());
    assert!(model.culling_outgrows_cache());
    assert_coherent_equals_full(model);
}

fn assert_coherent_equals_full(model: Arc<ServedModel>) {
    let (mut coherent, _) = CutMirror::new(Arc::clone(&model));
    let (mut full, _) = CutMirror::new(Arc::clone(&model));
    full.set_full_pass(true);
    let mut views = Vec::new();
    // Slow orbit (0.2°), fast orbit (5°), at a slant over the plane.
    for (i, step_deg) in (0..120).map(|i| (i, if i < 60 { 0.2f32 } else { 5.0 })) {
        let a = (i as f32 * step_deg).to_radians();
        views.push(view(
            0,
            camera([1.3 * a.cos(), 1.3 * a.sin(), 0.6], [0.0; 3]),
        ));
    }
    // A jittered approach, then a wider field of view and another viewport.
    for i in 0..40 {
        let d = 2.0 - 0.04 * i as f32;
        let jitter = if i % 3 == 0 { 0.01 } else { -0.004 };
        views.push(view(
            0,
            camera([0.2 + jitter, -0.5 * d, d], [0.1, jitter, 0.0]),
        ));
    }
    let mut wide = view(0, camera([0.2, -0.2, 0.4], [0.1, 0.0, 0.0]));
    wide.camera.fov_y_rad = 1.3;
    views.push(wide);
    wide.viewport_px = [800, 300];
    views.push(wide);
    let mut windowed = view(0, camera([0.2, -0.2, 0.45], [0.1, 0.0, 0.0]));
    windowed.mode = ViewMode::OnDemand {
        window_px: [100, 100, 200, 200],
    };
    views.push(windowed);
    for i in 0..20 {
        let mut v = view(
            0,
            camera([0.2, -0.2 - 0.01 * i as f32, 0.45], [0.1, 0.0, 0.0]),
        );
        v.budget_bytes = (i % 2 == 0).then_some(300);
        views.push(v);
    }
    let (mut tested, mut cut) = (0usize, 0usize);
    for (seq, mut v) in views.into_iter().enumerate() {
        v.seq = seq as u32 + 1;
        let before = full.cut_len();
        let a = coherent.apply_view(&v).unwrap();
        let b = full.apply_view(&v).unwrap();
        assert_eq!(a, b, "view {seq}");
        assert_eq!(full.last_tested(), before);
        if (1..60).contains(&seq) {
            tested += coherent.last_tested();
            cut += coherent.cut_len();
        }
    }
    assert!(
        tested * 4 < cut,
        "slow orbit tested {tested} of {cut} cut nodes"
    );
}
