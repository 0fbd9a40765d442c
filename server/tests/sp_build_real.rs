//! Builder invariants on the real inputs of `../shared/data` (skipped with a note when that
//! folder is absent): every point in exactly one leaf, counts adding up, σ sorted, frames
//! orthonormal, means inside their points, balanced splits, depth within node ids, codebooks.

#[path = "sp_build/check.rs"]
mod check;

use std::path::{Path, PathBuf};

use cas_server::import::{ImportOptions, import_paths};
use cas_server::sp::{BuildParams, build_codebooks, build_tree};
use check::{check_codebooks, check_tree};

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

fn check_file(relative: &str, expect_color: bool) {
    let Some(path) = data_file(relative) else {
        return;
    };
    let cloud = import_paths(&[path], &ImportOptions::default())
        .unwrap_or_else(|e| panic!("{relative}: {e}"));
    assert_eq!(cloud.colors.is_some(), expect_color, "{relative}: colour");
    let params = BuildParams::default();
    let tree = build_tree(&cloud, &params, &|_| {}).unwrap_or_else(|e| panic!("{relative}: {e}"));
    check_tree(&cloud, &tree, &params);
    let books = build_codebooks(&tree.nodes, params.codebook_sizes);
    check_codebooks(&books, params.codebook_sizes, expect_color);
    // A real model uses (nearly) the whole σ_p codebook.
    assert!(
        books.sigma_p.len() > params.codebook_sizes[0].min(tree.len()) / 2,
        "{relative}: {}",
        books.sigma_p.len()
    );
}

#[test]
fn bunny_mesh() {
    check_file("meshes/bunny.obj", false);
}

#[test]
fn autzen_trim_lidar() {
    check_file("lidar/autzen-trim.laz", true);
}

#[test]
fn fragment_pcd() {
    check_file("points/fragment.pcd", true);
}

#[test]
fn chameleon_ply() {
    check_file("points/chameleon4k.ply", true);
}

#[test]
fn raw_bunny_scans() {
    check_file("scans/bunny-raw/bun.conf", false);
}
