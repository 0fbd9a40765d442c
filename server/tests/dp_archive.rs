//! Differential archives: `build --kind differential` through the library, the reader's
//! checks on real DP sets (bunny mesh, teapot patches), the served form's payloads, and
//! refusal of damaged files.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod archive_common;
mod dp_common;

use archive_common::{fix_crcs, section, section_row};
use cas_protocol::dp::{DpDecoder, decode_block};
use cas_protocol::quant::ModelKind;
use cas_server::archive::{Archive, ArchiveError, ArchiveKind, ArchiveStats};
use cas_server::cli::build_dp::build_dp_archive;
use cas_server::cli::progress::NoProgress;
use cas_server::cut::ServedModel;
use cas_server::dp::{DpInput, DpParams, archive_parts, build_dp_set};

fn bunny_archive(dir: &std::path::Path) -> Option<std::path::PathBuf> {
    let input = dp_common::data_dir()?.join("meshes/bunny.obj");
    let out = dir.join("bunny-dp.cas");
    let summary = build_dp_archive(&[input], &DpParams::default(), &out, &NoProgress).unwrap();
    assert!(summary.dp_kept.unwrap() < summary.input_points);
    Some(out)
}

#[test]
fn bunny_archive_round_trips_every_dp() {
    let Some(mesh) = dp_common::load_mesh("bunny.obj") else {
        return;
    };
    let set = build_dp_set(DpInput::Mesh(&mesh), &DpParams::default()).unwrap();
    let parts = archive_parts(&set, 0.01, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("b.cas");
    cas_server::archive::write_archive(&path, &parts).unwrap();
    let archive = Archive::open(&path).unwrap();
    assert_eq!(archive.kind(), ArchiveKind::Differential);
    assert_eq!(archive.codec().kind, ModelKind::Differential);
    assert_eq!(archive.codec().dp, Some(set.codec));
    assert_eq!(archive.node_count(), set.tree.nodes.len());
    assert_eq!(archive.leaf_count(), set.stats.simplified);
    let dp = archive.dp().unwrap();
    let build = dp.build.unwrap();
    assert_eq!(build.sampled as usize, set.stats.sampled);
    assert_eq!(build.simplified as usize, set.stats.simplified);
    // Each stored record decodes to the node the encoder was given, within the codec's
    // quantization (the codec's own error bounds are tested in cas-protocol).
    let decoder = DpDecoder::new(&set.quant, &set.codec).unwrap();
    let diagonal =
        (glam::Vec3::from(set.quant.bbox_max) - glam::Vec3::from(set.quant.bbox_min)).length();
    for (i, original) in set.tree.nodes.iter().enumerate() {
        let (node, _) = decoder.decode(archive.record(i)).unwrap();
        assert_eq!(node, dp.nodes[i]);
        assert!(node.position.distance(original.position) < 1e-4 * diagonal);
        assert!(node.normal().dot(original.normal()) > 0.99);
    }
    let stats = ArchiveStats::compute(&archive).unwrap();
    let report = stats.dp.unwrap();
    assert!((14.0..15.5).contains(&report.bytes_per_dp), "{report:?}");
}

#[test]
fn served_payloads_are_one_and_two_record_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let Some(path) = bunny_archive(dir.path()) else {
        return;
    };
    let archive = Archive::open(&path).unwrap();
    assert_eq!(archive.up_hint(), None, "a mesh does not say");
    let served = ServedModel::from_archive("bunny-dp", &archive).unwrap();
    let codec = served.codec();
    let decoder = DpDecoder::new(&codec.quant, codec.dp.as_ref().unwrap()).unwrap();
    let dp = archive.dp().unwrap();
    let root = decode_block(&decoder, served.record(0), codec.has_color).unwrap();
    assert_eq!(root.nodes, vec![dp.nodes[0]]);
    let fc = archive.children(0).unwrap()[0];
    let pair = decode_block(&decoder, served.sibling_records(fc as u32), codec.has_color).unwrap();
    assert_eq!(pair.nodes, vec![dp.nodes[fc], dp.nodes[fc + 1]]);
    // Subtree bounds hold every leaf DP's centre.
    for leaf in (0..archive.node_count())
        .filter(|&i| archive.is_leaf(i))
        .step_by(97)
    {
        let mut i = Some(leaf);
        while let Some(node) = i {
            let b = served.bounds(node as u32);
            assert!(b.center.distance(dp.nodes[leaf].position) <= b.radius() * 1.0001);
            i = archive.parent(node);
        }
    }
}

#[test]
fn teapot_patches_build_through_the_cli_pipeline() {
    let Some(data) = dp_common::data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("teapot.cas");
    let params = DpParams {
        patch_samples: 16,
        ..DpParams::default()
    };
    let summary = build_dp_archive(
        &[data.join("patches/teapot.bpt")],
        &params,
        &out,
        &NoProgress,
    )
    .unwrap();
    assert_eq!(summary.input_points, 32 * 16 * 16);
    let archive = Archive::open(&out).unwrap();
    assert_eq!(archive.leaf_count() as u64, summary.dp_kept.unwrap());
    // The teaset is z-up; the served model tells clients so.
    assert_eq!(archive.up_hint(), Some(cas_protocol::msg::UpAxisHint::Z));
    let served = ServedModel::from_archive("teapot", &archive).unwrap();
    assert_eq!(served.info().up, Some(cas_protocol::msg::UpAxisHint::Z));
    // A patch file mixed with a mesh is refused before anything is built.
    let mixed = [
        data.join("patches/teapot.bpt"),
        data.join("meshes/bunny.obj"),
    ];
    let err = build_dp_archive(&mixed, &params, &out, &NoProgress).unwrap_err();
    assert!(err.to_string().contains("not a mix"), "{err}");
}

#[test]
fn damaged_dp_records_are_refused_with_the_section_named() {
    let dir = tempfile::tempdir().unwrap();
    let Some(path) = bunny_archive(dir.path()) else {
        return;
    };
    let good = std::fs::read(&path).unwrap();
    // Truncations anywhere are reported, never a panic.
    for cut in [good.len() - 1, good.len() / 2, 100, 31] {
        let short = dir.path().join("short.cas");
        std::fs::write(&short, &good[..cut]).unwrap();
        let err = Archive::open(&short).unwrap_err();
        assert!(
            matches!(
                err,
                ArchiveError::Truncated { .. } | ArchiveError::Malformed { .. }
            ),
            "{cut}: {err}"
        );
    }
    // A group count that claims more records than there are, with valid checksums: the
    // block check names the node records section.
    let mut bytes = good.clone();
    let records = section(&bytes, 4);
    // The first group count becomes 127 (one LEB128 byte): records are then read from the
    // middle of the old count.
    bytes[records.0] = 0x7f;
    let mut bytes2 = bytes.clone();
    fix_crcs(&mut bytes2);
    let bad = dir.path().join("bad.cas");
    std::fs::write(&bad, &bytes2).unwrap();
    match Archive::open(&bad) {
        Err(err) => assert!(err.to_string().contains("node records"), "{err}"),
        Ok(a) => panic!("opened with {} nodes", a.node_count()),
    }
    // Without section 6 the archive cannot be decoded.
    let mut bytes = good;
    let table_row = section_row(&bytes, 6);
    bytes[table_row..table_row + 4].copy_from_slice(&99u32.to_le_bytes());
    fix_crcs(&mut bytes);
    std::fs::write(&bad, &bytes).unwrap();
    let err = Archive::open(&bad).unwrap_err();
    assert!(matches!(err, ArchiveError::MissingSection { .. }), "{err}");
}
