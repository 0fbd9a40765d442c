use glam::{Vec2, Vec3};

use super::*;

/// Camera at +5 z looking at the origin, 90° vertical field of view.
fn camera() -> Camera {
    Camera {
        eye: [0.0, 0.0, 5.0],
        target: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: std::f32::consts::FRAC_PI_2,
        near: 0.1,
        far: 100.0,
    }
}

const VIEWPORT: [u32; 2] = [800, 600];

/// A node at `mu` with σ_p = `sigma` (all axes), mean normal `normal`, normal spread
/// `sigma_n` radians.
fn node(mu: [f32; 3], sigma: f32, normal: [f32; 3], sigma_n: f32) -> SpNode {
    let n = Vec3::from(normal).normalize();
    let a = n.any_orthonormal_vector();
    SpNode {
        mu_p: mu.into(),
        frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
        sigma_p: Vec3::splat(sigma),
        frame_n: [a, n.cross(a), n],
        sigma_n: Vec2::splat(sigma_n),
        color: None,
    }
}

fn facing_eye(mu: [f32; 3], sigma: f32) -> SpNode {
    node(mu, sigma, [0.0, 0.0, 1.0], 0.05)
}

#[test]
fn frustum_contains_spheres_in_front() {
    let cam = camera();
    assert_eq!(
        node_visible(&facing_eye([0.0; 3], 0.01), &cam, VIEWPORT),
        Visibility::Visible
    );
    // Near the right edge: at depth 5 the half-width is 5 · tan(45°) · 4/3 ≈ 6.67.
    assert!(node_visible(&facing_eye([6.5, 0.0, 0.0], 0.01), &cam, VIEWPORT).is_visible());
    // Centre just outside the top edge (half-height 5) but the sphere reaches in.
    assert!(node_visible(&facing_eye([0.0, 5.2, 0.0], 0.1), &cam, VIEWPORT).is_visible());
}

#[test]
fn frustum_excludes_spheres_outside() {
    let cam = camera();
    let culled = Visibility::Culled(CullReason::Frustum);
    // Behind the eye.
    assert_eq!(
        node_visible(&facing_eye([0.0, 0.0, 7.0], 0.1), &cam, VIEWPORT),
        culled
    );
    // Beyond the far plane: depth 105, radius 0.35.
    assert_eq!(
        node_visible(&facing_eye([0.0, 0.0, -100.0], 0.1), &cam, VIEWPORT),
        culled
    );
    // Outside the right plane by more than the radius.
    assert_eq!(
        node_visible(&facing_eye([7.5, 0.0, 0.0], 0.1), &cam, VIEWPORT),
        culled
    );
    // Above the top plane: the aspect ratio matters (it would be inside a square viewport's
    // horizontal extent, not the vertical one).
    assert_eq!(
        node_visible(&facing_eye([0.0, 5.6, 0.0], 0.1), &cam, VIEWPORT),
        culled
    );
    assert!(node_visible(&facing_eye([5.6, 0.0, 0.0], 0.1), &cam, VIEWPORT).is_visible());
}

#[test]
fn back_facing_cone_is_culled_and_front_or_wide_is_not() {
    let cam = camera();
    let away = node([0.0; 3], 0.01, [0.0, 0.0, -1.0], 0.05);
    assert_eq!(
        node_visible(&away, &cam, VIEWPORT),
        Visibility::Culled(CullReason::BackFace)
    );
    let toward = node([0.0; 3], 0.01, [0.0, 0.0, 1.0], 0.05);
    assert!(node_visible(&toward, &cam, VIEWPORT).is_visible());
    // Tangent to the view direction: some normals may face the eye.
    let grazing = node([0.0; 3], 0.01, [1.0, 0.0, 0.0], 0.05);
    assert!(node_visible(&grazing, &cam, VIEWPORT).is_visible());
    // Slightly beyond 90°: the cone (γσ_n = 0.175 rad) still reaches the eye.
    let tilted = node([0.0; 3], 0.01, [1.0, 0.0, -0.1], 0.05);
    assert!(node_visible(&tilted, &cam, VIEWPORT).is_visible());
    // A cone wider than π/2 is never culled, even pointing straight away.
    let wide = node([0.0; 3], 0.01, [0.0, 0.0, -1.0], 0.5);
    assert!(node_visible(&wide, &cam, VIEWPORT).is_visible());
    // Nor is a node whose sphere holds the eye.
    let around_eye = node([0.0, 0.0, 4.9], 0.1, [0.0, 0.0, -1.0], 0.01);
    assert!(node_visible(&around_eye, &cam, VIEWPORT).is_visible());
}

#[test]
fn back_face_accounts_for_sphere_size() {
    let cam = camera();
    // A big node close to the eye facing away by 100°: a point at its edge sees the eye at a
    // different angle than its centre, so it must not be culled.
    let dir = Vec3::new(100f32.to_radians().sin(), 0.0, 100f32.to_radians().cos());
    let big_near = node([0.0, 0.0, 4.0], 0.2, dir.into(), 0.01);
    assert!(node_visible(&big_near, &cam, VIEWPORT).is_visible());
    let small_far = node([0.0; 3], 0.001, dir.into(), 0.01);
    assert_eq!(
        node_visible(&small_far, &cam, VIEWPORT),
        Visibility::Culled(CullReason::BackFace)
    );
}

#[test]
fn extents_follow_gamma_sigma_focal_over_depth() {
    let cam = camera();
    let g = ViewGeometry::new(&cam, VIEWPORT);
    // F = 600 / (2 · tan 45°) = 300 px.
    assert!((g.focal_px() - 300.0).abs() < 1e-3);
    let mut n = facing_eye([0.0; 3], 0.01);
    n.sigma_p = Vec3::new(0.02, 0.01, 0.005);
    let a = node_screen_extents_px(&n, &cam, VIEWPORT);
    let expected = [0.02, 0.01, 0.005].map(|s| GAMMA * s * 300.0 / 5.0);
    for i in 0..3 {
        assert!(
            (a[i] - expected[i]).abs() < 1e-4,
            "α{} = {} vs {}",
            i + 1,
            a[i],
            expected[i]
        );
    }
    // Twice as far, half the size.
    n.mu_p = Vec3::new(0.0, 0.0, -5.0);
    let far = node_screen_extents_px(&n, &cam, VIEWPORT);
    assert!((far[0] - expected[0] / 2.0).abs() < 1e-4);
}

#[test]
fn extents_are_guarded_for_nonpositive_and_nan_depth() {
    let cam = camera();
    let g = ViewGeometry::new(&cam, VIEWPORT);
    // On the eye plane (z = 0) and behind it: sized as on the near plane, finite and large.
    for mu in [[0.0, 0.0, 5.0], [0.0, 0.0, 9.0]] {
        let a = node_screen_extents_px(&facing_eye(mu, 0.01), &cam, VIEWPORT);
        let at_near = GAMMA * 0.01 * g.focal_px() / cam.near;
        assert!(a.iter().all(|v| v.is_finite()), "{a:?}");
        assert!((a[0] - at_near).abs() < 1e-3, "{a:?} vs {at_near}");
    }
    let nan = facing_eye([f32::NAN, 0.0, 0.0], 0.01);
    assert_eq!(node_screen_extents_px(&nan, &cam, VIEWPORT), [0.0; 3]);
    // Non-finite bounds never count as visible.
    assert_eq!(
        node_visible(&nan, &cam, VIEWPORT),
        Visibility::Culled(CullReason::Frustum)
    );
    let mut inf_sigma = facing_eye([0.0; 3], 0.01);
    inf_sigma.sigma_p.x = f32::INFINITY;
    assert!(!node_visible(&inf_sigma, &cam, VIEWPORT).is_visible());
}

#[test]
fn culled_nodes_generate_no_points() {
    let cam = camera();
    let behind = facing_eye([0.0, 0.0, 7.0], 0.1);
    assert_eq!(points_to_generate(&behind, &cam, VIEWPORT), 0);
    // Visible and about 1 px: at least one point.
    let g = ViewGeometry::new(&cam, VIEWPORT);
    let sigma_1px = 5.0 / (GAMMA * g.focal_px());
    assert!(points_to_generate(&facing_eye([0.0; 3], sigma_1px), &cam, VIEWPORT) >= 1);
}

#[test]
fn window_test_uses_projected_sphere() {
    let cam = camera();
    let g = ViewGeometry::new(&cam, VIEWPORT);
    let b = |mu: [f32; 3]| NodeBounds::from_node(&facing_eye(mu, 0.01));
    // The origin projects to the viewport centre (400, 300).
    assert!(g.sphere_touches_window(&b([0.0; 3]), [390, 290, 20, 20]));
    assert!(!g.sphere_touches_window(&b([0.0; 3]), [0, 0, 100, 100]));
    // +x is to the right, +y is up (smaller pixel y).
    assert!(g.sphere_touches_window(&b([3.0, 2.5, 0.0]), [500, 0, 300, 300]));
    assert!(!g.sphere_touches_window(&b([3.0, 2.5, 0.0]), [0, 300, 400, 300]));
    // A sphere through the near plane covers every window.
    let close = NodeBounds::from_node(&facing_eye([0.0, 0.0, 4.95], 0.1));
    assert!(g.sphere_touches_window(&close, [0, 0, 1, 1]));
}

#[test]
fn matrices_agree_with_the_planes() {
    let cam = camera();
    let g = ViewGeometry::new(&cam, VIEWPORT);
    let clip_from_model = g.clip_from_view() * g.view_from_model();
    for p in [
        Vec3::ZERO,
        Vec3::new(6.0, -4.0, 0.0),
        Vec3::new(-1.0, 2.0, -50.0),
    ] {
        let c = clip_from_model * p.extend(1.0);
        let ndc = c.truncate() / c.w;
        let inside_ndc = ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0 && (0.0..=1.0).contains(&ndc.z);
        assert_eq!(inside_ndc, g.sphere_in_frustum(p, 0.0), "{p}");
    }
    assert!(!g.sphere_in_frustum(Vec3::new(7.0, 0.0, 0.0), 0.0));
}
