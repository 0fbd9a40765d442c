//! `cas-bench report --quick` end to end on the real bunny and its real QSplat file: CSV rows
//! for every distance with both systems' bytes and image PSNR, the bytes-against-PSNR curve of
//! each system, bytes per frame of both along an orbit, PNG plots that decode and are not
//! blank, a report.md naming every system and embedding its plots. Skipped with a note when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use cas_bench::report::{ReportArgs, run_report};

#[test]
fn quick_report_writes_rows_plots_and_markdown() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if !data.join("peers/qsplat/bunny.qs").exists() {
        println!("{} has no QSplat files; skipping", data.display());
        return;
    }
    let out = tempfile::tempdir().unwrap();
    let args = ReportArgs {
        models: Vec::new(),
        quick: true,
        data,
        out: out.path().to_path_buf(),
    };
    let report = run_report(&args).unwrap();
    let md = std::fs::read_to_string(&report).unwrap();
    for needle in [
        "ours packed KB",
        "QSplat KB",
        "COPC",
        "bunny-512x512.png",
        "**sum**",
        "## Paths: bytes per frame",
        "bunny-path-orbit-512x512.png",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle:?}:\n{md}");
    }
    let csv = std::fs::read_to_string(out.path().join("bunny-512x512.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    for row in rows {
        let fields: Vec<&str> = row.split(',').collect();
        assert!(fields[1].parse::<u64>().unwrap() > 0, "{row}");
        assert!(!fields[9].is_empty(), "no QSplat bytes in {row}");
        // PSNR of ours and of QSplat against the mesh: finite, plausible dB.
        for at in [15, 19] {
            let psnr: f64 = fields[at].parse().unwrap();
            assert!(psnr > 10.0 && psnr < 80.0, "{row}");
        }
    }
    let curve = std::fs::read_to_string(out.path().join("bunny-curve-d24-512x512.csv")).unwrap();
    let systems: Vec<&str> = curve
        .lines()
        .skip(1)
        .map(|l| &l[..l.find(',').unwrap()])
        .collect();
    assert_eq!(
        systems,
        ["ours", "ours", "ours", "QSplat", "QSplat", "QSplat"],
        "{curve}"
    );
    assert!(image::open(out.path().join("bunny-curve-d24-512x512.png")).is_ok());
    // The orbit: every frame has both systems; the first carries our startup and initial cut,
    // and an orbit keeps asking both for nodes the first view did not need.
    let path = std::fs::read_to_string(out.path().join("bunny-path-orbit-512x512.csv")).unwrap();
    let frames: Vec<Vec<u64>> = path
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .take(6)
                .map(|f| f.parse().unwrap_or(0))
                .collect()
        })
        .collect();
    assert_eq!(frames.len(), 8, "{path}");
    assert!(frames[0][2] > 5_000 && frames[0][4] > 5_000, "{path}");
    let later = |col: usize| frames[1..].iter().map(|f| f[col]).sum::<u64>();
    assert!(later(2) > 0 && later(4) > 0, "{path}");
    assert!(image::open(out.path().join("bunny-path-orbit-512x512.png")).is_ok());
    let png = image::open(out.path().join("bunny-512x512.png"))
        .unwrap()
        .to_rgb8();
    let mut colours = std::collections::HashSet::new();
    for p in png.pixels() {
        colours.insert(p.0);
    }
    assert!(png.width() > 400 && png.height() > 300);
    assert!(
        colours.len() > 8,
        "plot is blank: {} colours",
        colours.len()
    );
    // Our line is red, QSplat's blue: both must be drawn.
    assert!(
        png.pixels()
            .any(|p| p.0[0] > 150 && p.0[1] < 80 && p.0[2] < 80)
    );
    assert!(png.pixels().any(|p| p.0[2] > 150 && p.0[0] < 80));
}
