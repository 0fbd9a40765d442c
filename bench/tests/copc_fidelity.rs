//! Image fidelity of a real COPC scan: the reference draws every input point of
//! lion-takanawa as a disc, and both our converged cut and the COPC viewer's chunks are
//! measured against it, unlit. Skipped with a note when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use cas_bench::curve::{CurveArgs, bytes_ratio_at_equal_psnr, run_curve};
use cas_bench::sweep::{SweepArgs, Systems, run_sweep};

#[test]
fn lion_far_view_is_measured_for_both_systems_and_traced_over_their_thresholds() {
    let copc = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/lidar/lion-takanawa.copc.laz");
    if !copc.exists() {
        println!("{} not found; skipping", copc.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours = cas_bench::ours::archive(dir.path(), "lion", &copc).unwrap();
    let rows = run_sweep(&SweepArgs {
        systems: Systems::new(ours.clone(), None, Some(copc.clone()), "384x384"),
        distances: "24".into(),
        reference: Some(copc.clone()),
        images: None,
        csv: None,
    })
    .unwrap();
    let row = &rows[0];
    for f in [row.ours_fidelity.unwrap(), row.copc_fidelity.unwrap()] {
        assert!(f.psnr_db > 30.0 && f.psnr_db < 80.0, "{row:?}");
        assert!(f.hole_fraction < 0.05 && f.silhouette_iou > 0.5, "{row:?}");
    }

    let points = run_curve(&CurveArgs {
        ours,
        qsplat: None,
        copc: Some(copc.clone()),
        reference: copc,
        distance: 24.0,
        size: "384x384".into(),
        scales: "0.5,1".into(),
        qsplat_px: String::new(),
        copc_px: "64,2".into(),
        csv: None,
    })
    .unwrap();
    let of = |system: &str| -> Vec<_> { points.iter().filter(|p| p.system == system).collect() };
    let (ours, theirs) = (of("ours"), of("COPC"));
    assert_eq!((ours.len(), theirs.len()), (2, 2), "{points:?}");
    // A lower threshold fetches at least as much; the sweep's own point is the 2 px one.
    assert!(theirs[0].bytes <= theirs[1].bytes, "{points:?}");
    assert_eq!(Some(theirs[1].bytes), row.copc_scratch);
    assert!(ours[0].bytes < ours[1].bytes, "{points:?}");
    for p in &points {
        assert!(
            p.fidelity.psnr_db > 20.0 && p.fidelity.psnr_db < 80.0,
            "{p:?}"
        );
    }
    assert_eq!(bytes_ratio_at_equal_psnr(&points).len(), 2);
}
