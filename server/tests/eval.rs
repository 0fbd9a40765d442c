//! The §6.2.3 measures on a real model: cuts cover every input point once, quality and rate
//! grow with the cut level, and the whole-model fallback behaves as a nearest-point bound.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod bunny_source;

use bunny_source::bunny_obj;

use std::path::Path;

use cas_server::archive::{Archive, ArchiveParts, write_archive};
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::eval::{EvalError, Matching, cut_at_level, evaluate};
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use cas_server::sp::BuildParams;

fn build_bunny(dir: &Path, input: &Path) -> (Archive, PointCloud) {
    let opts = BuildOptions {
        params: BuildParams::default(),
        import: ImportOptions::default(),
        point_map: true,
    };
    let out = dir.join("bunny.cas");
    build_archive(&[input.to_path_buf()], &opts, &out, &NoProgress).unwrap();
    let cloud = import_paths(&[input.to_path_buf()], &ImportOptions::default()).unwrap();
    (Archive::open(&out).unwrap(), cloud)
}

#[test]
fn every_cut_covers_each_input_point_once() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, _) = build_bunny(dir.path(), &input);
    for level in 0..=archive.max_depth() + 1 {
        let cut = cut_at_level(&archive, level);
        let in_cut: std::collections::HashSet<usize> = cut.iter().copied().collect();
        let points: u64 = cut.iter().map(|&i| u64::from(archive.point_count(i))).sum();
        assert_eq!(points, archive.input_points(), "level {level}");
        for &i in &cut {
            let mut up = archive.parent(i);
            while let Some(p) = up {
                assert!(
                    !in_cut.contains(&p),
                    "level {level}: {p} is an ancestor of {i}"
                );
                up = archive.parent(p);
            }
        }
    }
    assert_eq!(
        cut_at_level(&archive, archive.max_depth()).len(),
        archive.leaf_count()
    );
}

#[test]
fn quality_and_rate_grow_with_the_level() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, cloud) = build_bunny(dir.path(), &input);
    let levels = [Some(4), Some(6), Some(8), Some(10), None];
    let reports = evaluate(&archive, &cloud, &levels, &|_| {}).unwrap();
    for pair in reports.windows(2) {
        assert!(pair[1].nodes_in_cut > pair[0].nodes_in_cut);
        assert!(pair[1].bits_per_vertex > pair[0].bits_per_vertex);
        assert!(pair[1].psnr_db > pair[0].psnr_db, "{pair:?}");
    }
    let leaves = reports.last().unwrap();
    assert_eq!(leaves.level, archive.max_depth());
    assert_eq!(leaves.nodes_in_cut, archive.leaf_count());
    assert_eq!(leaves.matching, Matching::NodePoints);
    let expected_bpv =
        (archive.leaf_count() * archive.record_len() * 8) as f64 / cloud.positions.len() as f64;
    assert!((leaves.bits_per_vertex - expected_bpv).abs() < 1e-9);
    for r in &reports {
        assert_eq!(r.generated_points, archive.input_points());
        for v in [r.psnr_db, r.psnr_plane_db, r.psnr_reverse_db] {
            assert!(v.is_finite() && v > 20.0, "{r:?}");
        }
    }
    // The thesis reports ~70 dB for dense scans; bunny's sample spacing caps the leaves lower.
    assert!(leaves.psnr_db > 50.0, "{leaves:?}");
    assert!(leaves.psnr_db > reports[1].psnr_db + 5.0, "{reports:?}");
}

#[test]
fn whole_model_matching_is_never_worse_than_per_node() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, cloud) = build_bunny(dir.path(), &input);
    // Same records without the point map, so the generated points are identical.
    let parts = ArchiveParts {
        codec: archive.codec().clone(),
        input_points: archive.input_points(),
        leaf_size: archive.header().leaf_size,
        first_child: archive.first_child_array().to_vec(),
        point_count: archive.point_counts().to_vec(),
        records: archive.records().to_vec(),
        record_len: archive.record_len(),
        point_map: None,
        unified: None,
        dp_build: None,
        up: None,
    };
    let no_map_path = dir.path().join("no-map.cas");
    write_archive(&no_map_path, &parts).unwrap();
    let no_map = Archive::open(&no_map_path).unwrap();
    let levels = [Some(6), None];
    let with = evaluate(&archive, &cloud, &levels, &|_| {}).unwrap();
    let without = evaluate(&no_map, &cloud, &levels, &|_| {}).unwrap();
    for (a, b) in with.iter().zip(&without) {
        assert_eq!(b.matching, Matching::WholeModel);
        // Any input point is at least as near as the nearest one of the node.
        assert!(b.rms <= a.rms * (1.0 + 1e-6), "{a:?} {b:?}");
        // Parallel sums may round differently; the measures themselves do not change.
        assert!((a.psnr_plane_db - b.psnr_plane_db).abs() < 1e-9);
        assert!((a.psnr_reverse_db - b.psnr_reverse_db).abs() < 1e-9);
        assert_eq!(a.bits_per_vertex, b.bits_per_vertex);
    }
    // Near the root a node's own points are few of the model's, so the bound is strict.
    assert!(without[0].rms < with[0].rms);
}

#[test]
fn other_input_is_refused() {
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, mut cloud) = build_bunny(dir.path(), &input);
    cloud.positions.truncate(1000);
    cloud.normals.truncate(1000);
    let err = evaluate(&archive, &cloud, &[None], &|_| {}).unwrap_err();
    assert!(
        matches!(err, EvalError::InputMismatch { input: 1000, .. }),
        "{err}"
    );
}

/// A greedy bit-budget cut is a cut (every input point once, no ancestor with a descendant)
/// and keeps its budget; on the bunny, splitting the thickest nodes first measures better than
/// the level cut of the same bits: it spends the nodes where the surface curves.
#[test]
fn greedy_cuts_keep_their_budget_and_thickness_first_beats_levels_on_the_bunny() {
    use cas_server::eval::{CutSpec, SplitPriority, evaluate_cuts};
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, cloud) = build_bunny(dir.path(), &input);
    let bits_per_node = (archive.record_len() * 8) as f64;
    let n = archive.input_points() as f64;
    for level in [8u32, 10] {
        let nodes = cut_at_level(&archive, level).len();
        let bpv = nodes as f64 * bits_per_node / n;
        let cuts = [
            CutSpec::Level(Some(level)),
            CutSpec::Bits {
                bits_per_vertex: bpv,
                priority: SplitPriority::Thickness,
            },
            CutSpec::Bits {
                bits_per_vertex: bpv,
                priority: SplitPriority::Size,
            },
        ];
        let r = evaluate_cuts(&archive, &cloud, &cuts, &|_| {}).unwrap();
        let by_level = &r[0];
        assert_eq!(r[1].selection, "greedy-thickness");
        assert_eq!(r[2].selection, "greedy-size");
        for greedy in &r[1..] {
            assert!(greedy.nodes_in_cut <= nodes && greedy.nodes_in_cut + 1 >= nodes);
            assert_eq!(greedy.generated_points, archive.input_points());
            assert!(greedy.bits_per_vertex <= bpv + 1e-9);
            println!(
                "level {level}: {:.2} dB; {} at {bpv:.2} bpv: {:.2} dB",
                by_level.psnr_db, greedy.selection, greedy.psnr_db
            );
            // On the bunny, thickness-first wins at every rate measured; size-first trades
            // places with level cuts here (and wins by 1.7 dB on autzen-full, BENCHMARKS.md).
            if greedy.selection == "greedy-thickness" {
                assert!(
                    greedy.psnr_db >= by_level.psnr_db,
                    "{:.2} dB < level {:.2} dB",
                    greedy.psnr_db,
                    by_level.psnr_db
                );
            }
        }
    }
    // The cut itself: no node with an ancestor in it.
    let sigma: Vec<[f32; 3]> = (0..archive.node_count()).map(|_| [1.0; 3]).collect();
    let cut = cas_server::eval::greedy_cut(&archive, &sigma, 300, SplitPriority::Size);
    let in_cut: std::collections::HashSet<usize> = cut.iter().copied().collect();
    assert!(cut.len() <= 300 && cut.len() > 250);
    let points: u64 = cut.iter().map(|&i| u64::from(archive.point_count(i))).sum();
    assert_eq!(points, archive.input_points());
    for &i in &cut {
        let mut up = archive.parent(i);
        while let Some(p) = up {
            assert!(!in_cut.contains(&p));
            up = archive.parent(p);
        }
    }
}

/// Normals conditioned on position (the unified Gaussian) follow the bunny's curvature inside
/// each node: at coarse cuts the mean angle to the nearest original's normal drops by more
/// than a fifth, and the positions, generated from the same unit samples, are the same.
#[test]
fn unified_nodes_generate_better_normals_from_the_same_positions() {
    use cas_server::eval::{CutSpec, Pca, evaluate_cuts_with};
    let Some(input) = bunny_obj() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (archive, cloud) = build_bunny(dir.path(), &input);
    let cuts = [CutSpec::Level(Some(6)), CutSpec::Level(Some(10))];
    let run = |pca| evaluate_cuts_with(&archive, &cloud, &cuts, pca, &|_| {}).unwrap();
    let (separate, unified) = (run(Pca::Separate), run(Pca::Unified));
    for (s, u) in separate.iter().zip(&unified) {
        assert_eq!((s.pca, u.pca), (Pca::Separate, Pca::Unified));
        let (ns, nu) = (s.normal_error_deg.unwrap(), u.normal_error_deg.unwrap());
        assert!(nu < 0.8 * ns, "level {}: {nu} against {ns}", s.level);
        assert!((s.psnr_db - u.psnr_db).abs() < 1e-9, "{s:?} {u:?}");
        assert_eq!(
            (s.color_psnr_db, u.color_psnr_db),
            (None, None),
            "the bunny has no colour"
        );
    }

    // Without the point map there is nothing to estimate the correlations from.
    let opts = BuildOptions {
        params: BuildParams::default(),
        import: ImportOptions::default(),
        point_map: false,
    };
    let no_map = dir.path().join("no-map.cas");
    build_archive(std::slice::from_ref(&input), &opts, &no_map, &NoProgress).unwrap();
    let no_map = Archive::open(&no_map).unwrap();
    let err = evaluate_cuts_with(&no_map, &cloud, &cuts, Pca::Unified, &|_| {}).unwrap_err();
    assert!(
        matches!(err, EvalError::UnifiedNeedsPointMap { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("--no-point-map"), "{err}");
}
