//! Every importer on its real file from `../shared/data` (counts from the data README, sane
//! bounding boxes and colours) and on a truncated copy (a `Malformed` error, no panic).

#[path = "import_support.rs"]
mod support;

use std::path::{Path, PathBuf};

use cas_server::import::{
    ImportError, ImportOptions, PointCloud, import_paths, import_paths_with_report,
};
use support::*;

fn read_only() -> ImportOptions {
    ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    }
}

/// World-space bounding box (min, max) of a cloud.
fn world_bbox(cloud: &PointCloud) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &p in &cloud.positions {
        let w = world(cloud.offset, p);
        for a in 0..3 {
            lo[a] = lo[a].min(w[a]);
            hi[a] = hi[a].max(w[a]);
        }
    }
    (lo, hi)
}

/// Distinct colours, as a check that colours were decoded rather than filled.
fn distinct_colors(cloud: &PointCloud) -> usize {
    let mut colors = cloud.colors.clone().expect("cloud has colours");
    colors.sort_unstable();
    colors.dedup();
    colors.len()
}

struct Expect {
    file: &'static str,
    points: usize,
    triangles: Option<usize>,
    normals_in_file: bool,
    colors: bool,
    /// Rough size of the bounding box diagonal, in the file's units.
    diagonal: (f64, f64),
}

const FILES: &[Expect] = &[
    Expect {
        file: "meshes/bunny.obj",
        points: 35_947,
        triangles: Some(69_451),
        normals_in_file: false,
        colors: false,
        diagonal: (0.2, 0.3),
    },
    Expect {
        file: "meshes/armadillo.obj",
        points: 43_243,
        triangles: Some(86_482),
        normals_in_file: false,
        colors: false,
        diagonal: (1.0, 3.0),
    },
    Expect {
        file: "meshes/venus.off",
        points: 50_002,
        triangles: Some(100_000),
        normals_in_file: false,
        colors: false,
        diagonal: (0.5, 3.0),
    },
    Expect {
        file: "meshes/horse.ply",
        points: 48_485,
        triangles: Some(96_966),
        normals_in_file: true,
        colors: false,
        diagonal: (0.1, 1.0),
    },
    Expect {
        file: "meshes/laurana.ply",
        points: 27_861,
        triangles: Some(49_954),
        normals_in_file: false,
        colors: true,
        diagonal: (1.0, 1000.0),
    },
    Expect {
        file: "points/chameleon4k.ply",
        points: 4_594,
        triangles: None,
        normals_in_file: true,
        colors: true,
        diagonal: (50.0, 200.0),
    },
    Expect {
        file: "points/fragment.pcd",
        points: 113_662,
        triangles: None,
        normals_in_file: true,
        colors: true,
        diagonal: (1.0, 20.0),
    },
    Expect {
        file: "lidar/autzen-trim.laz",
        points: 110_000,
        triangles: None,
        normals_in_file: false,
        colors: true,
        diagonal: (1000.0, 2000.0),
    },
    Expect {
        file: "lidar/lion-takanawa.copc.laz",
        points: 341_989,
        triangles: None,
        normals_in_file: false,
        colors: true,
        diagonal: (3.0, 20.0),
    },
    Expect {
        file: "lidar/lone-star.copc.laz",
        points: 518_862,
        triangles: None,
        normals_in_file: false,
        colors: false,
        diagonal: (30.0, 100.0),
    },
    Expect {
        file: "scans/bunny-raw/bun.conf",
        points: 362_272,
        triangles: None,
        normals_in_file: false,
        colors: false,
        diagonal: (0.2, 0.35),
    },
];

#[test]
fn every_real_file_imports_with_its_documented_counts() {
    let Some(data) = shared_data() else { return };
    for e in FILES {
        let (cloud, report) = import_paths_with_report(&[data.join(e.file)], &read_only())
            .unwrap_or_else(|err| panic!("{}: {err}", e.file));
        let (lo, hi) = world_bbox(&cloud);
        let diagonal = (0..3).map(|a| (hi[a] - lo[a]).powi(2)).sum::<f64>().sqrt();
        println!(
            "{}: {} points, bbox {lo:?}..{hi:?} (diagonal {diagonal:.3}), {report:?}",
            e.file,
            cloud.positions.len()
        );
        assert_eq!(cloud.positions.len(), e.points, "{}", e.file);
        assert_eq!(
            cloud.faces.as_ref().map(Vec::len),
            e.triangles,
            "{}",
            e.file
        );
        assert_eq!(report.merge.dropped_points, 0, "{}", e.file);
        assert!(
            diagonal > e.diagonal.0 && diagonal < e.diagonal.1,
            "{}: diagonal {diagonal}",
            e.file
        );
        // The offset is the bbox centre, so local coordinates are centred.
        let centre = [0, 1, 2].map(|a| 0.5 * (lo[a] + hi[a]) - cloud.offset[a]);
        assert!(
            centre.iter().all(|c| c.abs() < 1e-3 * diagonal),
            "{}: centre {centre:?}",
            e.file
        );
        // File normals are kept (unit length); without them, no normals were asked for.
        if e.normals_in_file {
            assert_eq!(cloud.normals.len(), e.points, "{}", e.file);
            assert!(
                cloud
                    .normals
                    .iter()
                    .all(|n| (dot(*n, *n) - 1.0).abs() < 1e-3),
                "{}",
                e.file
            );
        } else {
            assert!(cloud.normals.is_empty(), "{}", e.file);
        }
        assert_eq!(cloud.colors.is_some(), e.colors, "{}", e.file);
        if e.colors {
            assert!(
                distinct_colors(&cloud) > 100,
                "{}: too few distinct colours",
                e.file
            );
        }
    }
}

#[test]
fn lidar_keeps_full_precision_through_the_offset() {
    let Some(data) = shared_data() else { return };
    let path = data.join("lidar/autzen-trim.laz");
    let cloud = import_paths(std::slice::from_ref(&path), &read_only()).unwrap();
    assert!(
        cloud.offset[0] > 600_000.0 && cloud.offset[1] > 800_000.0,
        "offset {:?}",
        cloud.offset
    );
    let mut reader = las::Reader::from_path(&path).unwrap();
    let first = reader.read_points(1000).unwrap();
    for (i, ((x, y), z)) in first.x().zip(first.y()).zip(first.z()).enumerate() {
        let w = world(cloud.offset, cloud.positions[i]);
        // Coordinates are on a 0.01 ft grid; f32 after the offset is good to ~1e-4 ft here.
        let error = (w[0] - x).abs().max((w[1] - y).abs()).max((w[2] - z).abs());
        assert!(error < 1e-3, "point {i}: error {error}");
    }
    // 8-bit values stored in 16-bit fields are used as they are.
    let colors = cloud.colors.unwrap();
    assert!(
        colors.iter().any(|c| c.iter().any(|&v| v > 200)),
        "colours look scaled down"
    );
}

#[test]
fn merged_inputs_share_one_offset() {
    let Some(data) = shared_data() else { return };
    let a = data.join("meshes/bunny.obj");
    let b = data.join("points/chameleon4k.ply");
    let alone = import_paths(std::slice::from_ref(&a), &read_only()).unwrap();
    let both = import_paths(&[a, b], &read_only()).unwrap();
    assert_eq!(both.positions.len(), 35_947 + 4_594);
    // The bunny's points keep their world positions; faces keep their indices.
    for i in [0, 1000, 35_946] {
        let (p, q) = (
            world(alone.offset, alone.positions[i]),
            world(both.offset, both.positions[i]),
        );
        assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-5), "point {i}");
    }
    assert_eq!(both.faces.as_ref().map(Vec::len), Some(69_451));
    // Only the chameleon has colour: the bunny's points are grey, the chameleon's are not.
    let colors = both.colors.unwrap();
    assert_eq!(colors[0], [128, 128, 128]);
    assert!(colors[35_947..].iter().any(|c| *c != [128, 128, 128]));
}

/// A copy of `path` cut to `fraction` of its bytes, with the same file name ending.
fn truncated_copy(path: &Path, fraction: f64) -> tempfile::NamedTempFile {
    let bytes = std::fs::read(path).expect("readable data file");
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .expect("file name");
    let suffix = &name[name.find('.').expect("an extension")..];
    temp_file(&bytes[..(bytes.len() as f64 * fraction) as usize], suffix)
}

fn expect_malformed(path: &Path, what: &str) -> String {
    match import_paths(&[path.to_path_buf()], &ImportOptions::default()) {
        Err(ImportError::Malformed { message, .. }) => {
            println!("{what}: {message}");
            message
        }
        other => panic!("{what}: expected Malformed, got {other:?}"),
    }
}

#[test]
fn truncated_copies_are_refused_with_a_location() {
    let Some(data) = shared_data() else { return };
    // (file, cut fraction, text the message must contain)
    let cases: &[(&str, f64, &str)] = &[
        ("meshes/bunny.obj", 0.5, "declares 69451 faces"),
        ("meshes/venus.off", 0.6, "file ends at face"),
        ("meshes/horse.ply", 0.3, "element vertex, row"),
        ("meshes/horse.ply", 0.8, "element face, row"),
        ("meshes/laurana.ply", 0.7, "element face, row"),
        ("points/chameleon4k.ply", 0.5, "element vertex, row"),
        ("points/fragment.pcd", 0.6, "inside point"),
        ("lidar/autzen-trim.laz", 0.6, "cannot open"),
        ("lidar/lion-takanawa.copc.laz", 0.6, "cannot open"),
        ("lidar/lone-star.copc.laz", 0.95, "cannot open"),
        ("scans/bunny-raw/bun000.ply", 0.3, "element vertex, row"),
        ("scans/bunny-raw/bun000.ply", 0.8, "element range_grid, row"),
    ];
    for &(file, fraction, needle) in cases {
        let copy = truncated_copy(&data.join(file), fraction);
        let message = expect_malformed(copy.path(), &format!("{file} at {fraction}"));
        assert!(
            message.contains(needle),
            "{file}: {message:?} lacks {needle:?}"
        );
    }
}

#[test]
fn obj_without_counts_is_refused_when_cut_inside_a_record() {
    let Some(data) = shared_data() else { return };
    // armadillo.obj states no counts, so a cut between lines looks like a smaller mesh; a cut
    // inside a vertex line is caught.
    let text = std::fs::read_to_string(data.join("meshes/armadillo.obj")).unwrap();
    let line_start = text[text.len() / 3..].find("\nv ").unwrap() + text.len() / 3 + 1;
    let cut = line_start + "v -0.3".len();
    let copy = temp_file(&text.as_bytes()[..cut], ".obj");
    let message = expect_malformed(copy.path(), "armadillo.obj cut in a v line");
    assert!(
        message.contains("expected 3 numbers") && message.contains("line"),
        "{message}"
    );
}

#[test]
fn conf_cut_inside_a_line_is_refused() {
    let Some(data) = shared_data() else { return };
    let folder = data.join("scans/bunny-raw");
    // Absolute scan paths, so the copy can live elsewhere.
    let text: String = std::fs::read_to_string(folder.join("bun.conf"))
        .unwrap()
        .lines()
        .map(|line| match line.strip_prefix("bmesh ") {
            Some(rest) => {
                let (file, numbers) = rest.split_once(' ').unwrap();
                format!("bmesh {} {numbers}\n", folder.join(file).display())
            }
            None => format!("{line}\n"),
        })
        .collect();
    let cut = text.find("bun090.ply").unwrap() + "bun090.ply 2.2e-05 -3.3".len();
    let copy = temp_file(&text.as_bytes()[..cut], ".conf");
    let message = expect_malformed(copy.path(), "bun.conf cut in a line");
    assert!(message.contains("line 4"), "{message}");
    // And the untruncated copy with absolute paths reads all ten scans.
    let whole = temp_file(text.as_bytes(), ".conf");
    assert_eq!(
        import_paths(&[whole.path().to_path_buf()], &read_only())
            .unwrap()
            .positions
            .len(),
        362_272
    );
}

#[test]
fn repository_bunny_matches_the_shared_one() {
    let local: PathBuf = repo_data().join("bunny.obj");
    let cloud = import_paths(&[local], &ImportOptions::default()).unwrap();
    assert_eq!(cloud.positions.len(), 35_947);
    assert_eq!(cloud.faces.as_ref().map(Vec::len), Some(69_451));
    assert_eq!(cloud.normals.len(), 35_947);
}
