//! The link model on the real bunny and its real QSplat file: ours converges in three rounds,
//! QSplat in one more round per level of groups it fetches (so a close view needs many), the
//! bytes are the sweep's, and faster or nearer links never take longer. Skipped with a note
//! when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use cas_bench::link::{LinksArgs, run_links};
use cas_bench::sweep::Systems;

#[test]
fn bunny_rounds_bytes_and_times_are_consistent() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let qs = data.join("peers/qsplat/bunny.qs");
    if !qs.exists() {
        println!("{} not found; skipping", qs.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let ours =
        cas_bench::ours::archive(dir.path(), "bunny", &data.join("meshes/bunny.obj")).unwrap();
    let systems = Systems::new(ours, Some(qs), None, "1024x1024");
    let args = LinksArgs {
        systems: systems.clone(),
        distances: "4".into(),
    };
    let rows = run_links(&args).unwrap();
    assert_eq!(rows.len(), 2 * 6);
    let sweep = cas_bench::sweep::run_sweep(&cas_bench::sweep::SweepArgs {
        systems,
        distances: "4".into(),
        reference: None,
        images: None,
        csv: None,
    })
    .unwrap();
    for r in &rows {
        assert!(
            r.first_image_s > 0.0 && r.first_image_s <= r.converged_s,
            "{r:?}"
        );
        match r.system {
            "ours" => {
                assert_eq!(r.fetches.rounds, 3);
                assert_eq!(r.fetches.bytes, sweep[0].ours_scratch_packed);
            }
            "QSplat" => {
                assert!(r.fetches.rounds > 5, "{r:?}");
                assert_eq!(Some(r.fetches.bytes), sweep[0].qsplat_scratch);
            }
            other => panic!("unexpected system {other}"),
        }
        for s in &rows {
            let same = s.system == r.system;
            let better = s.link.rate_mbit_s >= r.link.rate_mbit_s
                && s.link.round_trip_ms <= r.link.round_trip_ms;
            if same && better {
                assert!(s.converged_s <= r.converged_s, "{s:?} vs {r:?}");
            }
        }
    }
}
