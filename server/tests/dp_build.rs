//! The DP builder end to end, without the coverage measure: malformed patch files and
//! degenerate meshes give clear errors or are handled (never a panic), the hierarchy has the
//! breadth-first shape and conservative bounds the server relies on, and a DP set survives
//! encoding (and malformed set bytes are refused).

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod dp_common;

use std::collections::HashMap;

use cas_server::dp::orient::orient_patches;
use cas_server::dp::{
    DpError, DpInput, DpParams, DpSet, build_dp_set, decode_dp_set, encode_dp_set, parse_bpt,
};
use cas_server::import::PointCloud;
use dp_common::*;
use glam::{DVec3, Vec3};

fn teapot_text() -> Option<String> {
    Some(std::fs::read_to_string(data_dir()?.join("patches/teapot.bpt")).unwrap())
}

fn format_error(text: &str) -> (usize, String) {
    match parse_bpt(text) {
        Err(DpError::PatchFormat { line, message }) => (line, message),
        other => panic!("expected a patch format error, got {other:?}"),
    }
}

#[test]
fn malformed_real_patch_files_are_clear_errors() {
    let Some(text) = teapot_text() else { return };
    let lines: Vec<&str> = text.lines().collect();
    // Truncated in the middle of the vertex list (306 vertices announced).
    let truncated = lines[..200].join("\n");
    let (line, message) = format_error(&truncated);
    assert!(
        message.contains("file ends") && line == 200,
        "{line}: {message}"
    );
    // Truncated in the middle of a line.
    let cut = &text[..text.len() / 3];
    assert!(parse_bpt(cut).is_err());
    // An index out of range on patch 5 (line 6).
    let mut bad_index: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    bad_index[5] = bad_index[5].replacen("13,", "999,", 1);
    let (line, message) = format_error(&bad_index.join("\n"));
    assert!(line == 6 && message.contains("999"), "{line}: {message}");
    // NaN and infinity coordinates.
    for bad in ["nan", "inf", "-Infinity"] {
        let mut nan: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        nan[40] = format!("1.0,{bad},2.0");
        let (line, message) = format_error(&nan.join("\n"));
        assert!(
            line == 41 && message.contains("not finite"),
            "{line}: {message}"
        );
    }
    // Every prefix of the file fails cleanly (or, for whole-line prefixes, never panics).
    for end in (0..text.len()).step_by(97) {
        let _ = parse_bpt(&text[..end]);
    }
}

#[test]
fn teapot_patches_are_oriented_alike_and_outwards() {
    let Some(text) = teapot_text() else { return };
    let teapot = parse_bpt(&text).unwrap();
    assert_eq!(teapot.patches.len(), 32);
    let (oriented, flipped) = orient_patches(&teapot);
    println!("teapot: {flipped} of 32 patches flipped");
    // Where two patches share a boundary point, their normals agree (no patch faces the other
    // way than its neighbour).
    let mut seen: HashMap<[i64; 3], Vec<(usize, DVec3)>> = HashMap::new();
    for (k, patch) in oriented.patches.iter().enumerate() {
        for t in [0.25, 0.5, 0.75] {
            for (u, v) in [(t, 0.0), (t, 1.0), (0.0, t), (1.0, t)] {
                let point = patch.principal_at(u, v, 1e-12).unwrap();
                let key = (point.position * 1e6).round().as_i64vec3().to_array();
                seen.entry(key).or_default().push((k, point.normal));
            }
        }
    }
    let shared: Vec<_> = seen.values().filter(|list| list.len() > 1).collect();
    assert!(
        shared.len() > 100,
        "only {} shared boundary points",
        shared.len()
    );
    for list in shared {
        for pair in list.windows(2) {
            assert!(
                pair[0].1.dot(pair[1].1) > 0.0,
                "patches {} and {} disagree",
                pair[0].0,
                pair[1].0
            );
        }
    }
    // And they face outwards: the tessellation encloses a positive volume about the centroid.
    let n = 16;
    let grids: Vec<Vec<DVec3>> = oriented
        .patches
        .iter()
        .map(|p| {
            (0..=n)
                .flat_map(|i| (0..=n).map(move |j| (i, j)))
                .map(|(i, j)| p.position(i as f64 / n as f64, j as f64 / n as f64))
                .collect()
        })
        .collect();
    let centroid =
        grids.iter().flatten().sum::<DVec3>() / grids.iter().map(Vec::len).sum::<usize>() as f64;
    let mut volume = 0.0;
    for g in &grids {
        let at = |i: usize, j: usize| g[i * (n + 1) + j] - centroid;
        for i in 0..n {
            for j in 0..n {
                volume += (at(i, j).dot(at(i + 1, j).cross(at(i + 1, j + 1)))
                    + at(i, j).dot(at(i + 1, j + 1).cross(at(i, j + 1))))
                    / 6.0;
            }
        }
    }
    println!("teapot: enclosed volume {volume:.3}");
    assert!(volume > 0.0);
    // The builder uses the oriented patches: a body sample (away from the handle and spout,
    // which lie along the x axis) faces away from the axis.
    let set = build_dp_set(
        DpInput::Patches(&teapot),
        &DpParams {
            patch_samples: 12,
            simplify: false,
            ..DpParams::default()
        },
    )
    .unwrap();
    assert_eq!(
        (set.stats.sampled, set.stats.flipped_patches),
        (32 * 12 * 12, flipped)
    );
    let body = set.tree.leaves().filter(|d| {
        d.position.z > 0.8
            && d.position.z < 2.0
            && d.position.x.abs() < 1.5
            && Vec3::new(d.position.x, d.position.y, 0.0).length() > 1.2
    });
    for dp in body {
        assert!(
            dp.normal()
                .dot(Vec3::new(dp.position.x, dp.position.y, 0.0).normalize())
                > 0.0,
            "{dp:?}"
        );
    }

    // A sample count that would not fit in memory is refused before anything is allocated,
    // naming the largest that would.
    let err = build_dp_set(
        DpInput::Patches(&teapot),
        &DpParams {
            patch_samples: 20_000,
            ..DpParams::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("12800000000 points") && err.contains("--patch-samples 362 or fewer"),
        "{err}"
    );
}

fn square_mesh() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let n = 8;
    let points: Vec<DVec3> = (0..n * n)
        .map(|k| DVec3::new((k / n) as f64, (k % n) as f64, 0.1 * ((k / n) as f64).sin()))
        .collect();
    (points, grid_faces(n, n, false, false))
}

#[test]
fn degenerate_meshes_are_handled() {
    let (mut points, mut faces) = square_mesh();
    // An isolated vertex, zero-area faces (repeated index, collinear), and a non-manifold fin:
    // a third triangle on an interior edge.
    points.push(DVec3::new(50.0, 50.0, 50.0));
    points.push(DVec3::new(3.5, 3.5, 3.0));
    let fin = (points.len() - 1) as u32;
    faces.push([0, 0, 1]);
    faces.push([0, 1, 2]);
    faces.push([9, 10, fin]);
    let mesh = cloud(&points, faces);
    let set = build_dp_set(DpInput::Mesh(&mesh), &DpParams::default()).unwrap();
    assert_eq!(
        set.stats.skipped_vertices, 1,
        "only the isolated vertex has no DP"
    );
    assert_eq!(set.stats.degenerate_faces, 2);
    assert!(
        set.tree
            .nodes
            .iter()
            .all(|n| n.position.is_finite() && n.lambda_u.is_finite())
    );
    assert!(decode_dp_set(&encode_dp_set(&set).unwrap()).is_ok());
}

#[test]
fn unusable_inputs_are_clear_errors() {
    let (points, _) = square_mesh();
    let no_faces = PointCloud {
        faces: None,
        ..cloud(&points, Vec::new())
    };
    assert!(matches!(
        build_dp_set(DpInput::Mesh(&no_faces), &DpParams::default()),
        Err(DpError::Mesh(_))
    ));
    let only_degenerate = cloud(&points, vec![[0, 0, 1], [3, 3, 3]]);
    assert!(matches!(
        build_dp_set(DpInput::Mesh(&only_degenerate), &DpParams::default()),
        Err(DpError::Empty(_))
    ));
    let out_of_range = cloud(&points, vec![[0, 1, 640]]);
    let err = build_dp_set(DpInput::Mesh(&out_of_range), &DpParams::default()).unwrap_err();
    assert!(err.to_string().contains("640"), "{err}");
    let mut nan_points = points.clone();
    nan_points[3] = DVec3::new(f64::NAN, 0.0, 0.0);
    assert!(
        build_dp_set(
            DpInput::Mesh(&cloud(&nan_points, vec![[0, 1, 3]])),
            &DpParams::default()
        )
        .is_err()
    );
    let (points, faces) = square_mesh();
    let mesh = cloud(&points, faces);
    for bad in [
        DpParams {
            epsilon: 0.0,
            ..DpParams::default()
        },
        DpParams {
            epsilon: 1.5,
            ..DpParams::default()
        },
        DpParams {
            delta: Some(-1.0),
            ..DpParams::default()
        },
        DpParams {
            shrink: 1.0,
            ..DpParams::default()
        },
    ] {
        assert!(
            matches!(
                build_dp_set(DpInput::Mesh(&mesh), &bad),
                Err(DpError::BadParam { .. })
            ),
            "{bad:?}"
        );
    }
    let empty = parse_bpt("0\n0\n").unwrap();
    assert!(matches!(
        build_dp_set(DpInput::Patches(&empty), &DpParams::default()),
        Err(DpError::Empty(_))
    ));
}

fn bunny_set() -> Option<DpSet> {
    let bunny = load_mesh("bunny.obj")?;
    Some(build_dp_set(DpInput::Mesh(&bunny), &DpParams::default()).unwrap())
}

#[test]
fn tree_is_breadth_first_with_conservative_bounds() {
    let Some(set) = bunny_set() else { return };
    let tree = &set.tree;
    let n = tree.nodes.len();
    assert_eq!(
        n,
        2 * set.stats.simplified - 1,
        "full binary tree over the simplified DPs"
    );
    let mut internal = 0u32;
    for i in 0..n {
        if tree.first_child[i] != 0 {
            assert_eq!(
                tree.first_child[i],
                2 * internal + 1,
                "breadth-first: internal node {i}"
            );
            internal += 1;
            let c = tree.first_child[i] as usize;
            assert_eq!((tree.parent[c], tree.parent[c + 1]), (i as u32, i as u32));
            assert_eq!(
                tree.leaf_count[i],
                tree.leaf_count[c] + tree.leaf_count[c + 1]
            );
        }
    }
    // Every leaf rectangle corner lies in every ancestor's sphere; every leaf normal in its cone.
    for leaf in (0..n).filter(|&i| tree.first_child[i] == 0) {
        let dp = &tree.nodes[leaf];
        let mut a = leaf;
        loop {
            let node = &tree.nodes[a];
            for corner in dp.corners() {
                assert!(
                    corner.distance(node.position) <= tree.bound_radius[a] * (1.0 + 1e-5),
                    "sphere of {a}"
                );
            }
            let angle = node.normal().dot(dp.normal()).clamp(-1.0, 1.0).acos();
            assert!(angle <= tree.cone_half_angle[a] + 1e-5, "cone of {a}");
            if tree.parent[a] == u32::MAX {
                break;
            }
            a = tree.parent[a] as usize;
        }
    }
    // Coarse nodes are DPs with frames and rectangles holding their children's.
    for i in (0..n).filter(|&i| tree.first_child[i] != 0) {
        let node = &tree.nodes[i];
        assert!(
            (node.dir_u.dot(node.dir_v)).abs() < 1e-4
                && (node.normal().length() - 1.0).abs() < 1e-4
        );
        assert!(node.lambda_u.abs() >= node.lambda_v.abs());
    }
}

#[test]
fn dp_set_round_trips_and_refuses_bad_bytes() {
    let Some(set) = bunny_set() else { return };
    let bytes = encode_dp_set(&set).unwrap();
    let per_node = bytes.len() as f64 / set.tree.nodes.len() as f64;
    assert!((14.0..15.1).contains(&per_node), "{per_node} B per node");
    let decoded = decode_dp_set(&bytes).unwrap();
    let tree = &decoded.set.tree;
    assert_eq!(tree.first_child, set.tree.first_child);
    assert_eq!(decoded.record_offsets.len(), tree.nodes.len());
    let step = (0..3)
        .map(|a| (set.quant.bbox_max[a] - set.quant.bbox_min[a]) / 65535.0)
        .fold(0.0, f32::max);
    for (a, b) in tree.nodes.iter().zip(&set.tree.nodes) {
        assert!(a.position.distance(b.position) <= step);
        assert!(a.normal().dot(b.normal()) > 0.9999);
        assert!(
            a.half_extent[0] >= b.half_extent[0] * 0.998
                && a.half_extent[1] >= b.half_extent[1] * 0.998
        );
    }
    // Garbage, truncation, a flipped topology bit and a wrong count are all errors.
    assert!(decode_dp_set(b"not a dp set at all, definitely not").is_err());
    for cut in [10, 60, 100, bytes.len() / 2, bytes.len() - 1] {
        assert!(decode_dp_set(&bytes[..cut]).is_err(), "cut at {cut}");
    }
    let mut flipped = bytes.clone();
    flipped[8 + 12 + 24 + 24 + 24] ^= 1;
    assert!(decode_dp_set(&flipped).is_err());
    let mut count = bytes.clone();
    count[12] ^= 0x10;
    assert!(decode_dp_set(&count).is_err());
}

/// The teacup's rim: coarse nodes fitted over leaves almost on a line once got curvatures
/// past f32's range (±inf), and the build stopped at encoding. Every node is finite now, and
/// no inner node bends more than the most curved leaf.
#[test]
fn the_teacup_builds_with_finite_bounded_curvatures() {
    let Some(dir) = data_dir() else { return };
    let text = std::fs::read_to_string(dir.join("patches/teacup.bpt")).unwrap();
    let set = parse_bpt(&text).unwrap();
    let built = build_dp_set(DpInput::Patches(&set), &DpParams::default()).unwrap();
    let nodes = &built.tree.nodes;
    let most_curved_leaf = nodes
        .iter()
        .enumerate()
        .filter(|(i, _)| built.tree.first_child[*i] == 0)
        .map(|(_, n)| n.lambda_u.abs().max(n.lambda_v.abs()))
        .fold(0.0f32, f32::max);
    for (i, n) in nodes.iter().enumerate() {
        assert!(
            n.position.is_finite() && n.lambda_u.is_finite() && n.lambda_v.is_finite(),
            "node {i}: {n:?}"
        );
        assert!(
            n.lambda_u.abs() <= most_curved_leaf * 1.0001,
            "node {i}: {n:?}"
        );
    }
    let bytes = encode_dp_set(&built).unwrap();
    decode_dp_set(&bytes).unwrap();
}
