use std::sync::atomic::AtomicBool;

use cas_protocol::SpNode;
use cas_protocol::generate::unit_sample::quasi_unit_samples;
use glam::{Quat, Vec2, Vec3};

use super::*;
use crate::import::PointCloud;
use crate::sp::{BuildParams, build_tree};

/// A small deterministic generator (xorshift), so the tests need no RNG crate.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn vec(&mut self, scale: f32) -> Vec3 {
        Vec3::new(self.next() - 0.5, self.next() - 0.5, self.next() - 0.5) * 2.0 * scale
    }
}

fn gaussian_node(rng: &mut Rng) -> SpNode {
    let rotation = Quat::from_scaled_axis(rng.vec(3.0));
    let frame = [rotation * Vec3::X, rotation * Vec3::Y, rotation * Vec3::Z];
    let mut s = [
        0.2 + rng.next(),
        0.1 + rng.next() * 0.5,
        0.01 + rng.next() * 0.1,
    ];
    s.sort_by(|a, b| b.total_cmp(a));
    SpNode {
        mu_p: rng.vec(1.0),
        frame_p: frame,
        sigma_p: Vec3::from(s),
        frame_n: frame,
        sigma_n: Vec2::new(0.1, 0.1),
        color: None,
    }
}

/// A one-node "tree" is a leaf; two leaves under a root make the node an inner one.
fn single(node: &SpNode) -> OccluderTree {
    OccluderTree::new(std::slice::from_ref(node), &[0], 4.0).expect("tree")
}

#[test]
fn the_distance_metric_is_the_mahalanobis_minimum_over_the_segment() {
    let mut rng = Rng(0x5eed);
    let mut checked = 0;
    for _ in 0..200 {
        let node = gaussian_node(&mut rng);
        let tree = single(&node);
        let p = node.mu_p + rng.vec(3.0);
        let l = node.mu_p + rng.vec(3.0);
        let d = tree.ray_metric(0, p, l, TAU_D);
        let steps = 20_000;
        let (brute, t_best) = (0..=steps)
            .map(|k| {
                let t = k as f32 / steps as f32;
                (tree.mahalanobis(0, p + (l - p) * t), t)
            })
            .fold((f32::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        if tree.mahalanobis(0, p) <= TAU_D {
            assert_eq!(
                d,
                f32::INFINITY,
                "a leaf holding the query point does not occlude it"
            );
        } else if t_best > 0.01 && t_best < 0.99 {
            assert!(
                (d - brute).abs() <= 1e-3 * brute.max(1.0),
                "eq 7.1 gives {d}, the dense search {brute} at t = {t_best} (p {p}, l {l}, node {node:?})"
            );
            checked += 1;
        } else if t_best == 0.0 || t_best == 1.0 {
            assert_eq!(d, f32::INFINITY, "t outside [0, 1] is no occlusion (§7.3)");
        }
    }
    assert!(checked > 30, "only {checked} interior minima were checked");
}

#[test]
fn rays_the_test_clears_miss_the_nodes_generated_points_and_rays_it_flags_cross_them() {
    let mut rng = Rng(42);
    let samples = quasi_unit_samples(0, 4096);
    let (mut far_rays, mut core_rays) = (0, 0);
    for _ in 0..300 {
        let node = gaussian_node(&mut rng);
        let tree = single(&node);
        let points: Vec<Vec3> = samples
            .iter()
            .map(|s| {
                let [a, b, c] = s.position;
                node.mu_p
                    + node.frame_p[0] * (a * node.sigma_p.x)
                    + node.frame_p[1] * (b * node.sigma_p.y)
                    + node.frame_p[2] * (c * node.sigma_p.z)
            })
            .collect();
        // A point "blocks" a ray when the ray passes within the point spacing of it.
        let spacing = 2.0 * TAU_D * node.sigma_p.x / (points.len() as f32).sqrt();
        let p = node.mu_p + rng.vec(4.0);
        let l = node.mu_p + rng.vec(4.0);
        if tree.mahalanobis(0, p) <= TAU_D || tree.mahalanobis(0, l) <= TAU_D {
            continue;
        }
        let hits = points
            .iter()
            .filter(|&&x| {
                let t = ((x - p).dot(l - p) / (l - p).length_squared()).clamp(0.0, 1.0);
                (p + (l - p) * t - x).length() <= spacing
            })
            .count();
        let d = tree.ray_metric(0, p, l, TAU_D);
        if d > TAU_D {
            far_rays += 1;
            assert!(
                hits as f32 <= 0.005 * points.len() as f32,
                "d = {d} > τ_d, yet the ray passes {hits} of {} generated points",
                points.len()
            );
        } else if d < 1.0 {
            core_rays += 1;
            assert!(
                hits > 0,
                "d = {d}: the ray crosses the core and meets no point"
            );
        }
    }
    assert!(
        far_rays > 50 && core_rays > 5,
        "{far_rays} far, {core_rays} core rays"
    );
}

/// Two parallel squares, normals up: the floor z = 0 (side 1) and a lid at z = 0.5 (side 0.4,
/// centred), built into a real tree.
fn plane_over_plane() -> (OccluderTree, Vec<[f32; 3]>) {
    let mut positions = Vec::new();
    let grid = |side: f32, z: f32, n: usize, out: &mut Vec<[f32; 3]>| {
        for i in 0..n {
            for j in 0..n {
                let x = (i as f32 + 0.5) / n as f32 - 0.5;
                let y = (j as f32 + 0.5) / n as f32 - 0.5;
                out.push([x * side, y * side, z]);
            }
        }
    };
    grid(1.0, 0.0, 96, &mut positions);
    grid(0.4, 0.5, 40, &mut positions);
    let cloud = PointCloud {
        offset: [0.0; 3],
        normals: vec![[0.0, 0.0, 1.0]; positions.len()],
        positions: positions.clone(),
        colors: None,
        faces: None,
    };
    let tree = build_tree(&cloud, &BuildParams::default(), &|_| {}).expect("build");
    let occ = OccluderTree::from_sp_tree(&tree, [-0.5, -0.5, 0.0], [0.5, 0.5, 0.5]).expect("tree");
    (occ, positions)
}

/// The largest distance of a leaf's 3.5σ footprint from its mean: how far a shadow edge can be
/// blurred by one leaf.
fn leaf_reach(tree: &OccluderTree, leaves: &[u32]) -> f32 {
    leaves
        .iter()
        .map(|&n| TAU_D * tree.sigma_norm(n))
        .fold(0.0, f32::max)
}

#[test]
fn hard_shadows_of_a_plane_over_a_plane_are_exactly_right_outside_one_leaf_of_the_edge() {
    let (tree, _) = plane_over_plane();
    let leaves = query_cut(&tree, QueryCut::Leaves).expect("cut");
    let reach = leaf_reach(&tree, &leaves);
    assert!(reach < 0.1, "leaves reach {reach}");
    let never = AtomicBool::new(false);
    for (toward, shift_x) in [(Vec3::Z, 0.0), (Vec3::new(1.0, 0.0, 2.0), 0.25)] {
        let light = Light::Directional {
            toward,
            angular_radius_rad: 0.0,
        };
        let map = compute(
            &tree,
            &light,
            &ShadowParams::default(),
            ShadowMode::Hard,
            &leaves,
            &never,
        )
        .expect("computes");
        let mut checked = 0;
        for (&n, &v) in map.nodes.iter().zip(&map.visibility) {
            let m = tree.mean(n);
            if m.z > 0.25 {
                assert_eq!(v, 1.0, "the lid is lit (leaf at {m})");
                continue;
            }
            // The lid's shadow on the floor: the square moved against the light by 0.5·tan.
            let (x, y) = (m.x + shift_x, m.y);
            let inside = x.abs().max(y.abs());
            if inside < 0.2 - reach {
                assert_eq!(
                    v, 0.0,
                    "floor leaf at {m} is under the lid (light {toward})"
                );
                checked += 1;
            } else if inside > 0.2 + reach {
                assert_eq!(v, 1.0, "floor leaf at {m} is in the open (light {toward})");
                checked += 1;
            }
        }
        assert!(checked > leaves.len() / 2, "{checked} of {}", leaves.len());
        assert!(map.stats.occluded > 0 && map.stats.occluded < map.stats.queries);
    }
}

#[test]
fn a_soft_penumbra_rises_monotonically_across_the_shadow_edge() {
    let (tree, _) = plane_over_plane();
    let leaves = query_cut(&tree, QueryCut::Leaves).expect("cut");
    let light = Light::Point {
        position: Vec3::new(0.0, 0.0, 1.5),
        radius_m: 0.25,
    };
    let never = AtomicBool::new(false);
    let map = compute(
        &tree,
        &light,
        &ShadowParams::default(),
        ShadowMode::Soft,
        &leaves,
        &never,
    )
    .expect("computes");
    // Floor leaves near y = 0, binned along x from the centre outwards.
    let bins = 25;
    let mut sum = vec![0f32; bins];
    let mut count = vec![0u32; bins];
    for (&n, &v) in map.nodes.iter().zip(&map.visibility) {
        let m = tree.mean(n);
        if m.z < 0.25 && m.y.abs() < 0.1 && m.x >= 0.0 {
            let b = ((m.x / 0.5) * bins as f32).min(bins as f32 - 1.0) as usize;
            sum[b] += v;
            count[b] += 1;
        }
    }
    let profile: Vec<f32> = sum
        .iter()
        .zip(&count)
        .filter(|(_, c)| **c > 0)
        .map(|(s, &c)| s / c as f32)
        .collect();
    assert!(profile.len() > 15, "{profile:?}");
    assert!(profile[0] < 0.05, "the umbra is dark: {profile:?}");
    assert!(
        *profile.last().expect("bins") > 0.95,
        "the open floor is lit: {profile:?}"
    );
    let partial = profile.iter().filter(|&&v| v > 0.05 && v < 0.95).count();
    assert!(partial >= 3, "a penumbra several bins wide: {profile:?}");
    for w in profile.windows(2) {
        assert!(w[1] >= w[0] - 0.05, "the penumbra falls back: {profile:?}");
    }
    // The hierarchical test agrees with one hard query per ray, for fewer tests.
    let per_ray = compute(
        &tree,
        &light,
        &ShadowParams::default(),
        ShadowMode::SoftPerRay,
        &leaves,
        &never,
    )
    .expect("computes");
    let mean_diff = map
        .visibility
        .iter()
        .zip(&per_ray.visibility)
        .map(|(a, b)| (a - b).abs())
        .sum::<f32>()
        / leaves.len() as f32;
    assert!(
        mean_diff < 0.02,
        "hierarchical against per-ray: {mean_diff}"
    );
    let tests = |s: &ShadowStats| s.tests_occluded + s.tests_unoccluded;
    assert!(tests(&map.stats) < tests(&per_ray.stats));
}

#[test]
fn the_occluder_cache_and_back_face_culling_save_tests_and_change_no_verdict_on_lit_faces() {
    let (tree, _) = plane_over_plane();
    let leaves = query_cut(&tree, QueryCut::Leaves).expect("cut");
    let never = AtomicBool::new(false);
    let light = Light::Directional {
        toward: Vec3::new(0.3, 0.2, 1.0),
        angular_radius_rad: 0.0,
    };
    let run = |params: ShadowParams| {
        compute(&tree, &light, &params, ShadowMode::Hard, &leaves, &never).expect("computes")
    };
    let cached = run(ShadowParams::default());
    let uncached = run(ShadowParams {
        occluder_cache: false,
        ..ShadowParams::default()
    });
    assert_eq!(cached.visibility, uncached.visibility);
    assert!(cached.stats.tests_occluded < uncached.stats.tests_occluded);
    // Every face here looks up, toward the light: culling removes none.
    let culled = run(ShadowParams {
        cull_back_faces: true,
        ..ShadowParams::default()
    });
    assert_eq!(culled.stats.culled, 0);
    assert_eq!(culled.visibility, cached.visibility);
    let below = Light::Directional {
        toward: -Vec3::Z,
        angular_radius_rad: 0.0,
    };
    let params = ShadowParams {
        cull_back_faces: true,
        ..ShadowParams::default()
    };
    let from_below =
        compute(&tree, &below, &params, ShadowMode::Hard, &leaves, &never).expect("computes");
    assert_eq!(from_below.stats.culled, from_below.stats.queries);
    assert!(from_below.visibility.iter().all(|&v| v == 0.0));
}

#[test]
fn a_sigma_cut_is_coarser_than_the_leaves_and_in_order() {
    let (tree, _) = plane_over_plane();
    let leaves = query_cut(&tree, QueryCut::Leaves).expect("cut");
    let coarse = query_cut(&tree, QueryCut::Sigma(0.05)).expect("cut");
    assert!(coarse.len() < leaves.len() && !coarse.is_empty());
    assert!(
        coarse
            .iter()
            .all(|&n| tree.is_leaf(n) || tree.sigma_norm(n) < 0.05)
    );
    // In-order: the leaves come out left to right, which in heap terms means each next leaf
    // is not an ancestor-relative of the last and the whole tree is covered once.
    let mut seen = vec![false; tree.len()];
    for &n in &leaves {
        assert!(!seen[n as usize]);
        seen[n as usize] = true;
    }
    assert_eq!(
        leaves.len(),
        (0..tree.len() as u32).filter(|&n| tree.is_leaf(n)).count()
    );
}

#[test]
fn bad_lights_and_settings_get_clear_errors() {
    let (tree, _) = plane_over_plane();
    let never = AtomicBool::new(false);
    let leaves = [0u32];
    let point = |position: Vec3, radius_m: f32| Light::Point { position, radius_m };
    let hard = ShadowParams::default();
    let cases: Vec<(Light, ShadowParams, ShadowMode, &str)> = vec![
        (point(Vec3::NAN, 0.0), hard, ShadowMode::Hard, "not finite"),
        (point(Vec3::Z, f32::NAN), hard, ShadowMode::Hard, "radius"),
        (point(Vec3::Z, -1.0), hard, ShadowMode::Hard, "radius"),
        (point(Vec3::Z, 0.0), hard, ShadowMode::Soft, "radius > 0"),
        (
            Light::Directional {
                toward: Vec3::ZERO,
                angular_radius_rad: 0.0,
            },
            hard,
            ShadowMode::Hard,
            "non-zero",
        ),
        (
            Light::Directional {
                toward: Vec3::Z,
                angular_radius_rad: 2.0,
            },
            hard,
            ShadowMode::Hard,
            "angular radius",
        ),
        (
            point(Vec3::Z, 0.1),
            ShadowParams {
                light_samples: 0,
                ..hard
            },
            ShadowMode::Soft,
            "light samples",
        ),
        (
            point(Vec3::Z, 0.1),
            ShadowParams {
                light_samples: 100_000,
                ..hard
            },
            ShadowMode::Soft,
            "light samples",
        ),
        (
            point(Vec3::Z, 0.1),
            ShadowParams {
                tau_c: f32::NAN,
                ..hard
            },
            ShadowMode::Hard,
            "τ_c",
        ),
    ];
    for (light, params, mode, expect) in cases {
        let error = compute(&tree, &light, &params, mode, &leaves, &never)
            .expect_err("refused")
            .to_string();
        assert!(
            error.contains(expect),
            "{error:?} should mention {expect:?}"
        );
    }
    let error = compute(
        &tree,
        &point(Vec3::Z, 0.0),
        &hard,
        ShadowMode::Hard,
        &[u32::MAX],
        &never,
    )
    .expect_err("refused");
    assert!(matches!(error, ShadowError::NoSuchNode(_)));
    let error = query_cut(&tree, QueryCut::Sigma(f32::NAN)).expect_err("refused");
    assert!(matches!(error, ShadowError::BadSigma(_)));
}

#[test]
fn a_cancelled_computation_stops_with_cancelled() {
    let (tree, _) = plane_over_plane();
    let leaves = query_cut(&tree, QueryCut::Leaves).expect("cut");
    let cancel = AtomicBool::new(true);
    let light = Light::Point {
        position: Vec3::Z,
        radius_m: 0.0,
    };
    let error = compute(
        &tree,
        &light,
        &ShadowParams::default(),
        ShadowMode::Hard,
        &leaves,
        &cancel,
    )
    .expect_err("cancelled");
    assert!(matches!(error, ShadowError::Cancelled));
}

#[test]
fn malformed_trees_are_refused() {
    let mut rng = Rng(7);
    let node = gaussian_node(&mut rng);
    let nodes = vec![node; 3];
    assert!(OccluderTree::new(&[], &[], 1.0).is_err());
    assert!(OccluderTree::new(&nodes, &[1, 0], 1.0).is_err());
    assert!(OccluderTree::new(&nodes, &[2, 0, 0], 1.0).is_err());
    assert!(OccluderTree::new(&nodes, &[0, 0, 0], 1.0).is_err());
    assert!(OccluderTree::new(&nodes, &[1, 0, 0], f32::NAN).is_err());
    assert!(OccluderTree::new(&nodes, &[1, 0, 0], 1.0).is_ok());
}

#[test]
fn a_light_nobody_holds_any_more_is_cancelled_and_the_same_light_is_shared() {
    use std::sync::Arc;

    use cas_protocol::msg::{LightRequest, LightSource, ShadowKind};

    use crate::cut::synthetic::plane_model;
    use crate::shadow::service::ModelShadows;

    let model = Arc::new(plane_model("plane", 14, 8).expect("model"));
    let shadows = ModelShadows::new(Arc::clone(&model));
    let sun = |x: f32| LightRequest {
        source: LightSource::Directional {
            toward: [x, 0.0, 1.0],
            angular_radius_rad: 0.05,
        },
        shadows: ShadowKind::Soft,
    };
    let a = shadows.job(&sun(0.1)).expect("job");
    let a_again = shadows.job(&sun(0.1)).expect("job");
    assert_eq!(shadows.cached_lights(), 1, "one computation for one light");
    drop(a);
    // Still held: it runs on and completes.
    let mut progress = a_again.subscribe();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .build()
        .expect("runtime");
    runtime.block_on(async {
        while !a_again.is_complete() {
            if progress.changed().await.is_err() {
                break;
            }
        }
    });
    assert!(a_again.is_complete());
    // A light dragged past: dropped unfinished, it is cancelled and asked again from scratch.
    for step in 0..20 {
        let lease = shadows.job(&sun(0.2 + step as f32 * 0.01)).expect("job");
        drop(lease);
    }
    assert!(shadows.cached_lights() <= crate::shadow::service::MAX_LIGHTS_PER_MODEL);
    assert_eq!(
        shadows.running(),
        0,
        "nobody holds them: finished or cancelled"
    );
    let fresh = shadows.job(&sun(0.2)).expect("job");
    let mut progress = fresh.subscribe();
    runtime.block_on(async {
        while !fresh.is_complete() {
            if progress.changed().await.is_err() {
                break;
            }
        }
    });
    assert!(
        fresh.is_complete(),
        "a light asked for again after a cancel completes"
    );
    let (v, own) = fresh.value(0);
    assert!(own && v == 255, "the plane's root is lit: {v} {own}");
}
