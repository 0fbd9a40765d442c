//! Statistical-point shadows against the mesh ray cast exactly (`cas_bench::shadow`), on real
//! meshes: the bundled bunny, and the horse of shared/data, whose file normals point inward
//! (the query offset must follow the light, not the normal). Small images keep it quick; the
//! figures at 512² and 1024² are in BENCHMARKS.md.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use cas_bench::shadow::compare;
use cas_server::shadow::ShadowParams;

fn archive(dir: &Path, name: &str, input: &Path) -> PathBuf {
    cas_bench::ours::archive(dir, name, input).unwrap()
}

fn check(name: &str, input: &Path, min_agreement: f64, max_soft: f64) {
    let dir = tempfile::tempdir().unwrap();
    let path = archive(dir.path(), name, input);
    let size = [160, 160];
    let (ours, images) = compare(
        &path,
        input,
        None,
        size,
        3.0,
        true,
        &ShadowParams::default(),
    )
    .unwrap();
    let (thesis, _) = compare(
        &path,
        input,
        None,
        size,
        3.0,
        false,
        &ShadowParams::thesis(),
    )
    .unwrap();
    println!("{name}: ours {ours:?}\nthesis {thesis:?}");
    assert!(
        ours.covered_px > 2000,
        "{name}: the model covers {} px",
        ours.covered_px
    );
    assert!(
        ours.truth_shadowed > 0.05 && ours.truth_shadowed < 0.95,
        "{name}: the default light leaves {:.1} % in shadow: nothing to compare",
        100.0 * ours.truth_shadowed
    );
    assert!(
        ours.hard_agreement >= min_agreement,
        "{name}: hard agreement {:.4} < {min_agreement}",
        ours.hard_agreement
    );
    assert!(ours.hard_agreement <= ours.hard_agreement_leaf_bound + 1e-9);
    let soft = ours.soft_mean_abs_difference.unwrap();
    assert!(
        soft <= max_soft,
        "{name}: soft mean |difference| {soft:.4} > {max_soft}"
    );
    // The shadow bias and the conservative bounds are what make it agree: the thesis'
    // settings, from the node means, speckle lit surface with shadow.
    assert!(
        ours.hard_agreement > thesis.hard_agreement + 0.05,
        "{name}: ours {:.4} against the thesis' settings {:.4}",
        ours.hard_agreement,
        thesis.hard_agreement
    );
    // The images are the comparison's own pixels: covered pixels are not background.
    let lit = images.truth.chunks(4).filter(|p| p[0] > 0).count() as u64;
    assert!(lit >= ours.covered_px / 2);
}

#[test]
fn the_bunnys_shadows_agree_with_ray_cast_ground_truth() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/bunny.obj");
    check("bunny", &input, 0.91, 0.08);
}

#[test]
fn a_mesh_with_inward_normals_gets_the_same_shadows() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes/horse.ply");
    if !input.exists() {
        println!("{} not found; skipping", input.display());
        return;
    }
    check("horse", &input, 0.93, 0.06);
}
