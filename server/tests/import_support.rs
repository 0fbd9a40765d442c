//! Helpers shared by the import tests (included with `#[path]`; as a test target of its own
//! it has no tests).
#![allow(dead_code)]

use std::io::Write;
use std::num::NonZero;
use std::path::{Path, PathBuf};

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

/// `../shared/data` next to the repository, or `None` (with a note) when it is absent.
pub fn shared_data() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: {} not found", dir.display());
        None
    }
}

/// The repository's own small data folder.
pub fn repo_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data")
}

/// Writes `bytes` to a fresh temporary file whose name ends in `suffix` (e.g. ".ply").
pub fn temp_file(bytes: &[u8], suffix: &str) -> tempfile::NamedTempFile {
    let mut file = tempfile::Builder::new()
        .suffix(suffix)
        .tempfile()
        .expect("temp file");
    file.write_all(bytes).expect("write temp file");
    file.flush().expect("flush temp file");
    file
}

pub fn tree(points: &[[f32; 3]]) -> ImmutableKdTree<f32, u32, 3, 32> {
    ImmutableKdTree::new_from_slice(points)
}

/// k nearest of `q` (itself included when it is in the tree), nearest first.
pub fn nearest(tree: &ImmutableKdTree<f32, u32, 3, 32>, q: &[f32; 3], k: usize) -> Vec<(f32, u32)> {
    tree.nearest_n::<SquaredEuclidean>(q, NonZero::new(k).expect("k > 0"))
        .into_iter()
        .map(|n| (n.distance, n.item))
        .collect()
}

pub fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Fraction of (point, one of its k nearest neighbours) pairs whose normals point into
/// opposite half-spaces: the measure of orientation flips.
pub fn flipped_pair_fraction(positions: &[[f32; 3]], normals: &[[f32; 3]], k: usize) -> f64 {
    let tree = tree(positions);
    let mut pairs = 0usize;
    let mut flipped = 0usize;
    for (i, p) in positions.iter().enumerate() {
        for (_, j) in nearest(&tree, p, k + 1) {
            if j as usize != i {
                pairs += 1;
                flipped += usize::from(dot(normals[i], normals[j as usize]) < 0.0);
            }
        }
    }
    flipped as f64 / pairs.max(1) as f64
}

/// World coordinates of a cloud's points, in f64.
pub fn world(offset: [f64; 3], p: [f32; 3]) -> [f64; 3] {
    [
        offset[0] + f64::from(p[0]),
        offset[1] + f64::from(p[1]),
        offset[2] + f64::from(p[2]),
    ]
}

/// Whether each point's neighbourhood (itself and its 16 nearest) is a surface: surface
/// variation λ₀/(λ₀+λ₁+λ₂) ≤ 0.1. Elsewhere (vegetation, clutter) a normal has no meaningful
/// sign, so orientation is judged on surface points.
pub fn on_surface(positions: &[[f32; 3]]) -> Vec<bool> {
    let tree = tree(positions);
    positions
        .iter()
        .map(|p| {
            let found = nearest(&tree, p, 17);
            let pts: Vec<[f64; 3]> = found
                .iter()
                .map(|&(_, j)| positions[j as usize].map(f64::from))
                .collect();
            let m = pts.len() as f64;
            let mean = [0, 1, 2].map(|a| pts.iter().map(|q| q[a]).sum::<f64>() / m);
            let mut cov = nalgebra::Matrix3::<f64>::zeros();
            for q in &pts {
                for r in 0..3 {
                    for c in 0..3 {
                        cov[(r, c)] += (q[r] - mean[r]) * (q[c] - mean[c]);
                    }
                }
            }
            let e = nalgebra::SymmetricEigen::new(cov).eigenvalues;
            let total = e.iter().sum::<f64>();
            total > 0.0 && e.iter().copied().fold(f64::INFINITY, f64::min) / total <= 0.1
        })
        .collect()
}

/// Like [`flipped_pair_fraction`], over pairs whose two points are both on a surface.
pub fn flipped_surface_pair_fraction(
    positions: &[[f32; 3]],
    normals: &[[f32; 3]],
    k: usize,
) -> (f64, f64) {
    let surface = on_surface(positions);
    let tree = tree(positions);
    let (mut pairs, mut flipped, mut all_pairs) = (0usize, 0usize, 0usize);
    for (i, p) in positions.iter().enumerate() {
        for (_, j) in nearest(&tree, p, k + 1) {
            let j = j as usize;
            if j == i {
                continue;
            }
            all_pairs += 1;
            if surface[i] && surface[j] {
                pairs += 1;
                flipped += usize::from(dot(normals[i], normals[j]) < 0.0);
            }
        }
    }
    (
        flipped as f64 / pairs.max(1) as f64,
        pairs as f64 / all_pairs.max(1) as f64,
    )
}
