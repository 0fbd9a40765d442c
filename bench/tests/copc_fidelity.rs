//! Image fidelity of a real COPC scan: the reference draws every input point of
//! lion-takanawa as a disc, and both our converged cut and the COPC viewer's chunks are
//! measured against it, unlit. Skipped with a note when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use cas_bench::sweep::{SweepArgs, Systems, run_sweep};

#[test]
fn lion_far_view_is_measured_for_both_systems() {
    let copc = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/lidar/lion-takanawa.copc.laz");
    if !copc.exists() {
        println!("{} not found; skipping", copc.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours = cas_bench::ours::archive(dir.path(), "lion", &copc).unwrap();
    let rows = run_sweep(&SweepArgs {
        systems: Systems::new(ours, None, Some(copc.clone()), "384x384"),
        distances: "24".into(),
        reference: Some(copc),
        images: None,
        csv: None,
    })
    .unwrap();
    let row = &rows[0];
    for f in [row.ours_fidelity.unwrap(), row.copc_fidelity.unwrap()] {
        assert!(f.psnr_db > 30.0 && f.psnr_db < 80.0, "{row:?}");
        assert!(f.hole_fraction < 0.05 && f.silhouette_iou > 0.5, "{row:?}");
    }
}
