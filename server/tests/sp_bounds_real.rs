//! Decoded nodes bound their points at every level: the σ_p classes represent the rare large
//! σ of the top of the tree as well as the common small ones (`cas_server::sp::codebook`).
//!
//! What is measured and bounded, on real models:
//! * the root and its children decode to within 10 % of their own σ_p¹ (before the coverage
//!   classes the bunny's root decoded to 0.61 of it and held 41 % of its points);
//! * the β shrink (§2.3) makes γσ_p¹ smaller than the points' extent by design where the
//!   curvature is high (down to half), so the sphere that must bound the points is the
//!   unshrunk one, γσ_p¹/β(σ_n¹), both decoded. It holds at least 90 % of every node's points (88 % asserted)
//!   and 99 % of the points of at least 99 % of the nodes: a Gaussian's 3.5σ sphere does not
//!   bound an uneven cluster exactly (the nodes' own float σ give about the same figures);
//! * class rounding leaves every node at ≥ 0.55 of its own σ_p¹ and those at depth ≤ 6 at ≥ 0.7
//!   (the worst are a few line-shaped nodes of stray scan points, σ_p¹/σ_p² ≈ 20, whose nearest
//!   class is shorter: one each in lion-takanawa and autzen-trim).
//!
//! A decoded mean is only known to within the μ_p quantization (`max_position_error`), so no
//! sphere is taken smaller than that: the builder splits sparse leaves down to single points,
//! whose σ_p is the floor, far below a quantization cell.
//!
//! Skipped with a note when `../shared/data` is absent.

use std::path::{Path, PathBuf};

use cas_protocol::point_count::GAMMA;
use cas_protocol::sp::SpDecoder;
use cas_protocol::{ModelCodec, quant::ModelKind};
use cas_server::import::{ImportOptions, import_paths};
use cas_server::sp::{BuildParams, build_codebooks, build_tree, quant_params};
use glam::Vec3;

fn data_file(relative: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(relative);
    if path.exists() {
        Some(path)
    } else {
        println!("{} not found; skipping", path.display());
        None
    }
}

const COARSE_DEPTH: u32 = 6;

fn check(relative: &str) {
    let Some(path) = data_file(relative) else {
        return;
    };
    let cloud = import_paths(&[path], &ImportOptions::default()).expect("import");
    let params = BuildParams::default();
    let tree = build_tree(&cloud, &params, &|_| {}).expect("build");
    let books = build_codebooks(&tree.nodes, params.codebook_sizes_for(tree.len()));
    let codec = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: quant_params(&cloud, &tree),
        codebooks: books,
        has_color: tree.nodes.first().is_some_and(|n| n.color.is_some()),
    };
    let encoder = cas_protocol::sp::SpEncoder::new(&codec);
    let decoder = SpDecoder::new(&codec);
    let position_error = cas_protocol::sp::position_code::max_position_error(&codec.quant);
    let mut worst_inside = 1.0f64;
    let mut worst_ratio = f32::INFINITY;
    let mut worst_node = 0;
    let depths = tree.depths();
    let mut worst_coarse_ratio = f32::INFINITY;
    let mut worst_own = 1.0f64;
    let mut under = 0usize;
    for (i, node) in tree.nodes.iter().enumerate() {
        let mut record = Vec::new();
        encoder.encode_nearest(node, &mut record);
        let decoded = decoder.decode(&record).expect("decodes");
        let radius = (GAMMA * decoded.sigma_p.x
            / cas_server::sp::beta(f64::from(decoded.sigma_n.x)) as f32)
            .max(position_error);
        let ratio = decoded.sigma_p.x / node.sigma_p.x;
        worst_ratio = worst_ratio.min(ratio);
        if depths[i] <= 1 {
            assert!(
                (ratio - 1.0).abs() <= 0.1,
                "{relative}: node {i} at depth {} decodes to {ratio:.3} of its σ_p¹",
                depths[i]
            );
        }
        if depths[i] <= COARSE_DEPTH {
            worst_coarse_ratio = worst_coarse_ratio.min(ratio);
        }
        let points = tree.points_of(i);
        let inside = points
            .iter()
            .filter(|&&p| {
                let pos = Vec3::from(cloud.positions[p as usize]);
                pos.distance(decoded.mu_p) <= radius
            })
            .count();
        let fraction = inside as f64 / points.len().max(1) as f64;
        let own_inside = points
            .iter()
            .filter(|&&p| {
                let pos = Vec3::from(cloud.positions[p as usize]);
                pos.distance(node.mu_p)
                    <= GAMMA * node.sigma_p.x
                        / cas_server::sp::beta(f64::from(node.sigma_n.x)) as f32
            })
            .count() as f64
            / points.len().max(1) as f64;
        worst_own = worst_own.min(own_inside);
        if fraction < 0.99 {
            under += 1;
        }
        if fraction < worst_inside {
            worst_inside = fraction;
            worst_node = i;
        }
    }
    println!(
        "{relative}: {} nodes; worst inside fraction {worst_inside:.4} (node {worst_node}); \
         worst decoded/own σ_p¹ {worst_ratio:.3}; worst with its own float σ_p {worst_own:.4}; \
         {under} nodes under 99 %; worst decoded/own σ_p¹ at depth ≤ {COARSE_DEPTH} \
         {worst_coarse_ratio:.3}",
        tree.len()
    );
    assert!(
        worst_inside >= 0.88,
        "{relative}: node {worst_node} has only {:.2} % of its points in its decoded sphere",
        100.0 * worst_inside
    );
    assert!(
        under * 100 <= tree.len(),
        "{relative}: {under} of {} nodes hold under 99 % of their points",
        tree.len()
    );
    assert!(
        worst_ratio >= 0.55,
        "{relative}: a node decodes to {worst_ratio:.3} of its own σ_p¹"
    );
    assert!(
        worst_coarse_ratio >= 0.7,
        "{relative}: a node at depth ≤ {COARSE_DEPTH} decodes to {worst_coarse_ratio:.3} of its σ_p¹"
    );
}

#[test]
fn bunny_nodes_bound_their_points() {
    check("meshes/bunny.obj");
}

#[test]
fn lion_nodes_bound_their_points() {
    check("lidar/lion-takanawa.copc.laz");
}

#[test]
fn autzen_trim_nodes_bound_their_points() {
    check("lidar/autzen-trim.laz");
}
