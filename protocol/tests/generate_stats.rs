//! Generated points reproduce the node's Gaussians: sample mean and covariance of positions,
//! tangent-plane normals and colours match μ and σ; quasi generation is deterministic.

mod common;

use cas_protocol::generate::unit_sample::quasi_unit_samples;
use cas_protocol::generate::{
    GeneratedPoint, NO_COLOR_GREY, NodeSampler, SampleMode, generate_points,
};
use cas_protocol::sp::{SpColor, SpNode};
use common::frame_from_angles;
use glam::{Vec2, Vec3};

fn test_node() -> SpNode {
    SpNode {
        mu_p: Vec3::new(1.0, -2.0, 30.0),
        frame_p: frame_from_angles(1.0, 2.0, 0.5),
        sigma_p: Vec3::new(0.5, 0.2, 0.05),
        frame_n: frame_from_angles(0.7, -1.0, 0.3),
        sigma_n: Vec2::new(0.15, 0.05),
        color: Some(SpColor {
            mu_c: Vec3::new(0.5, 0.4, 0.3),
            frame_c: frame_from_angles(2.0, 0.5, 1.0),
            sigma_c: Vec3::new(0.05, 0.02, 0.01),
        }),
    }
}

/// Mean and covariance, in units of σ, of `values` expressed along `axes` around `mu`.
fn standardized_moments<const D: usize>(
    values: impl Iterator<Item = [f64; D]>,
    sigma: [f64; D],
) -> ([f64; D], [[f64; D]; D]) {
    let samples: Vec<[f64; D]> = values
        .map(|v| std::array::from_fn(|i| v[i] / sigma[i]))
        .collect();
    let n = samples.len() as f64;
    let mean: [f64; D] = std::array::from_fn(|i| samples.iter().map(|s| s[i]).sum::<f64>() / n);
    let cov = std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            samples
                .iter()
                .map(|s| (s[i] - mean[i]) * (s[j] - mean[j]))
                .sum::<f64>()
                / n
        })
    });
    (mean, cov)
}

fn assert_standard<const D: usize>(
    what: &str,
    (mean, cov): ([f64; D], [[f64; D]; D]),
    tolerance: f64,
) {
    let worst_mean = mean.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let worst_cov = (0..D * D).fold(0.0f64, |m, k| {
        let (i, j) = (k / D, k % D);
        m.max((cov[i][j] - if i == j { 1.0 } else { 0.0 }).abs())
    });
    println!("{what}: max |mean| {worst_mean:.4} σ, max |cov − I| {worst_cov:.4}");
    for (i, (m, row)) in mean.iter().zip(&cov).enumerate() {
        assert!(m.abs() < tolerance, "{what}: mean[{i}] = {m} σ");
        for (j, c) in row.iter().enumerate() {
            let want = if i == j { 1.0 } else { 0.0 };
            assert!(
                (c - want).abs() < 2.0 * tolerance,
                "{what}: cov[{i}][{j}] = {c}"
            );
        }
    }
}

fn along(v: Vec3, origin: Vec3, frame: &[Vec3; 3]) -> [f64; 3] {
    let d = v.as_dvec3() - origin.as_dvec3();
    frame.map(|f| d.dot(f.as_dvec3()))
}

/// Log map of a normal around `frame` (pole f³): (α, β) on the tangent plane.
fn log_map(n: Vec3, frame: &[Vec3; 3]) -> [f64; 2] {
    let [x, y, z] = along(n, Vec3::ZERO, frame);
    let r = (x * x + y * y).sqrt();
    let theta = r.atan2(z);
    if r == 0.0 {
        [0.0, 0.0]
    } else {
        [theta * x / r, theta * y / r]
    }
}

fn check_statistics(points: &[GeneratedPoint], node: &SpNode, tolerance: f64) {
    let sigma_p = node.sigma_p.as_dvec3().to_array();
    let positions = points
        .iter()
        .map(|p| along(p.position, node.mu_p, &node.frame_p));
    assert_standard(
        "position",
        standardized_moments(positions, sigma_p),
        tolerance,
    );

    assert!(
        points
            .iter()
            .all(|p| (p.normal.length() - 1.0).abs() < 1e-5)
    );
    let sigma_n = node.sigma_n.as_dvec2().to_array();
    let normals = points.iter().map(|p| log_map(p.normal, &node.frame_n));
    assert_standard("normal", standardized_moments(normals, sigma_n), tolerance);

    let color = node.color.expect("test node has colour");
    let colours = points
        .iter()
        .map(|p| along(p.color, color.mu_c, &color.frame_c));
    assert_standard(
        "colour",
        standardized_moments(colours, color.sigma_c.as_dvec3().to_array()),
        tolerance,
    );
}

#[test]
fn quasi_points_match_the_node_gaussians() {
    let node = test_node();
    let mut points = Vec::new();
    generate_points(&node, 20_000, SampleMode::Quasi, &mut points);
    assert_eq!(points.len(), 20_000);
    check_statistics(&points, &node, 0.005);
}

#[test]
fn pseudo_points_match_the_node_gaussians() {
    let node = test_node();
    let mut points = Vec::new();
    generate_points(&node, 20_000, SampleMode::Pseudo { seed: 5 }, &mut points);
    // 20 000 independent samples: the standard error of a mean is 0.007 σ.
    check_statistics(&points, &node, 0.03);
}

#[test]
fn quasi_generation_is_deterministic_and_prefix_stable() {
    let node = test_node();
    let (mut a, mut b, mut short) = (Vec::new(), Vec::new(), Vec::new());
    generate_points(&node, 3000, SampleMode::Quasi, &mut a);
    generate_points(&node, 3000, SampleMode::Quasi, &mut b);
    generate_points(&node, 10, SampleMode::Quasi, &mut short);
    assert_eq!(a, b);
    assert_eq!(short[..], a[..10]);
    // Past the shared table the points come from the same sequence and arithmetic.
    let sampler = NodeSampler::new(&node);
    let direct: Vec<GeneratedPoint> = quasi_unit_samples(0, 3000)
        .iter()
        .map(|g| sampler.point(g))
        .collect();
    assert_eq!(a, direct);
    // Appends rather than replaces.
    generate_points(&node, 5, SampleMode::Quasi, &mut short);
    assert_eq!(short.len(), 15);
}

#[test]
fn pseudo_generation_depends_on_seed_and_node() {
    let node = test_node();
    let run = |node: &SpNode, seed| {
        let mut v = Vec::new();
        generate_points(node, 50, SampleMode::Pseudo { seed }, &mut v);
        v
    };
    assert_eq!(run(&node, 1), run(&node, 1));
    assert_ne!(run(&node, 1), run(&node, 2));
    let mut moved = node;
    moved.mu_p.x += 1.0;
    let shifted: Vec<Vec3> = run(&moved, 1)
        .iter()
        .map(|p| p.position - Vec3::X)
        .collect();
    let original: Vec<Vec3> = run(&node, 1).iter().map(|p| p.position).collect();
    assert_ne!(
        shifted, original,
        "nodes at different places must not share a pattern"
    );
}

#[test]
fn nodes_without_colour_are_grey_and_degenerate_sigma_is_finite() {
    let mut node = test_node();
    node.color = None;
    node.sigma_p = Vec3::new(1e-15, 1e-15, 1e-15);
    node.sigma_n = Vec2::new(3.0, 2.0); // past π: exercises the exact range reduction
    let mut points = Vec::new();
    generate_points(&node, 200, SampleMode::Quasi, &mut points);
    for p in &points {
        assert_eq!(p.color, Vec3::splat(NO_COLOR_GREY));
        assert!((p.position - node.mu_p).length() < 1e-5);
        assert!((p.normal.length() - 1.0).abs() < 1e-5, "{}", p.normal);
    }
    let mut none = Vec::new();
    generate_points(&node, 0, SampleMode::Quasi, &mut none);
    assert!(none.is_empty());
}

#[test]
fn colours_are_clamped_to_the_unit_cube() {
    let mut node = test_node();
    if let Some(c) = node.color.as_mut() {
        c.mu_c = Vec3::new(0.98, 0.02, 0.5);
        c.sigma_c = Vec3::new(0.3, 0.3, 0.3);
    }
    let mut points = Vec::new();
    generate_points(&node, 500, SampleMode::Quasi, &mut points);
    assert!(
        points
            .iter()
            .all(|p| p.color.cmpge(Vec3::ZERO).all() && p.color.cmple(Vec3::ONE).all())
    );
    assert!(
        points.iter().any(|p| p.color.x == 1.0),
        "the test should reach the clamp"
    );
}
