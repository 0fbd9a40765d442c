//! The peer-codec path of the Draco comparison on a real mesh: the exported input, measured as
//! if it were a decoder's output, matches the input exactly; moved off it, it does not.
//! Skipped with a note when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use cas_bench::points::{ExportArgs, PointsArgs, run_export, run_points};

#[test]
fn exported_bunny_measures_as_the_input_itself() {
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes/bunny.obj");
    if !input.exists() {
        println!("{} not found; skipping", input.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bunny.ply");
    let n = run_export(&ExportArgs {
        input: vec![input.clone()],
        out: out.clone(),
    })
    .unwrap();
    assert_eq!(n, 35_947);
    let args = PointsArgs {
        points: out.clone(),
        against: vec![input.clone()],
    };
    let same = run_points(&args).unwrap();
    assert_eq!(same.points, n);
    assert!(same.rms < 1e-6 && same.rms_reverse < 1e-6, "{same:?}");
    // Half the points dropped: the reverse measure sees the gaps, the forward one does not.
    let text = std::fs::read(&out).unwrap();
    let header_end = text.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let half = n / 2;
    let mut halved = String::from_utf8(text[..header_end].to_vec())
        .unwrap()
        .replace(
            &format!("element vertex {n}"),
            &format!("element vertex {half}"),
        )
        .into_bytes();
    halved.extend_from_slice(&text[header_end..header_end + half * 12]);
    std::fs::write(&out, halved).unwrap();
    let halved = run_points(&args).unwrap();
    assert_eq!(halved.points, half);
    assert!(halved.rms < 1e-6);
    assert!(halved.psnr_reverse_db < 60.0, "{halved:?}");
}
