//! Normal estimation and orientation on real scans: the raw Stanford bunny range scans (merged
//! through bun.conf), airborne LIDAR, and the bunny mesh with its faces ignored.

#[path = "import_support.rs"]
mod support;

use cas_server::import::{ImportOptions, import_paths, import_paths_with_report};
use cas_server::normals::{Orientation, estimate_normals};
use support::*;

#[test]
fn conf_transforms_line_the_raw_scans_up_with_the_mesh() {
    let Some(data) = shared_data() else { return };
    let no_normals = ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    };
    let scans = import_paths(&[data.join("scans/bunny-raw/bun.conf")], &no_normals).unwrap();
    let mesh = import_paths(&[data.join("meshes/bunny.obj")], &no_normals).unwrap();
    assert_eq!(scans.positions.len(), 362_272);
    // Both in one frame (world = offset + local), as f32 around the mesh's offset.
    let shift = |cloud: &cas_server::import::PointCloud, p: [f32; 3]| {
        let w = world(cloud.offset, p);
        [0, 1, 2].map(|a| (w[a] - mesh.offset[a]) as f32)
    };
    let mesh_points: Vec<[f32; 3]> = mesh.positions.iter().map(|&p| shift(&mesh, p)).collect();
    let tree = tree(&mesh_points);
    let mut sum2 = 0.0f64;
    for &p in &scans.positions {
        let (d2, _) = nearest(&tree, &shift(&scans, p), 1)[0];
        sum2 += f64::from(d2);
    }
    let rms = (sum2 / scans.positions.len() as f64).sqrt();
    println!("raw scans to mesh vertices: RMS {rms:.6} m");
    // The mesh's vertex spacing is about 0.5-1 mm; a wrong rotation convention gives cm.
    assert!(rms < 1.5e-3, "RMS {rms}");
}

#[test]
fn raw_bunny_scan_normals_are_consistent_and_outward() {
    let Some(data) = shared_data() else { return };
    let (scans, report) = import_paths_with_report(
        &[data.join("scans/bunny-raw/bun.conf")],
        &ImportOptions::default(),
    )
    .unwrap();
    assert_eq!(report.normals.estimated, 362_272);
    let flipped = flipped_pair_fraction(&scans.positions, &scans.normals, 8);
    println!(
        "raw bunny: flipped neighbour pairs {:.4} %, report {report:?}",
        100.0 * flipped
    );
    assert!(flipped < 0.01, "flipped fraction {flipped}");
    // Outward, not merely consistent: compare with the mesh's area-weighted normals.
    let mesh = import_paths(&[data.join("meshes/bunny.obj")], &ImportOptions::default()).unwrap();
    let shift = [0, 1, 2].map(|a| (scans.offset[a] - mesh.offset[a]) as f32);
    let tree = tree(&mesh.positions);
    let agree = scans
        .positions
        .iter()
        .zip(&scans.normals)
        .filter(|(p, n)| {
            let q = [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]];
            let (_, j) = nearest(&tree, &q, 1)[0];
            dot(**n, mesh.normals[j as usize]) > 0.0
        })
        .count();
    let agree = agree as f64 / scans.positions.len() as f64;
    println!(
        "raw bunny: {:.3} % agree in sign with the mesh normals",
        100.0 * agree
    );
    assert!(agree > 0.97, "agreement {agree}");
}

#[test]
fn lidar_normals_are_consistent_and_point_up() {
    let Some(data) = shared_data() else { return };
    for file in ["lidar/autzen-trim.laz", "lidar/lone-star.copc.laz"] {
        let (cloud, report) =
            import_paths_with_report(&[data.join(file)], &ImportOptions::default()).unwrap();
        let all = flipped_pair_fraction(&cloud.positions, &cloud.normals, 8);
        let (surface, share) = flipped_surface_pair_fraction(&cloud.positions, &cloud.normals, 8);
        println!(
            "{file}: flipped neighbour pairs {:.3} % of all, {:.3} % of the {:.1} % on surfaces; {report:?}",
            100.0 * all,
            100.0 * surface,
            100.0 * share
        );
        // Vegetation and clutter (no surface, so no meaningful sign) keep the overall figure
        // above 1 % (autzen-trim 1.3 %, lone-star 2.8 %); on surfaces flips are rare.
        assert!(surface < 0.01, "{file}: flipped surface pairs {surface}");
        assert!(all < 0.03, "{file}: flipped pairs {all}");
        // Walls may face either way; everything flatter than 60° from vertical faces the sky.
        let not_walls: Vec<_> = cloud.normals.iter().filter(|n| n[2].abs() > 0.5).collect();
        let up = not_walls.iter().filter(|n| n[2] > 0.0).count() as f64 / not_walls.len() as f64;
        // (autzen-trim 99.6 %, lone-star 95.4 %: some sloped roofs there are reached from
        // walls and keep the walls' sign.)
        assert!(
            up > 0.93,
            "{file}: only {up} of the non-wall normals point up"
        );
    }
}

#[test]
fn knn_normals_of_the_bunny_mesh_agree_with_its_face_normals() {
    let Some(data) = shared_data() else { return };
    let mesh = import_paths(&[data.join("meshes/bunny.obj")], &ImportOptions::default()).unwrap();
    let faces = mesh.faces.as_ref().unwrap();
    let mut referenced = vec![false; mesh.positions.len()];
    for f in faces {
        for &i in f {
            referenced[i as usize] = true;
        }
    }
    let knn = estimate_normals(&mesh.positions, 16, Orientation::Outward);
    let (mut agree, mut total) = (0usize, 0usize);
    for i in (0..mesh.positions.len()).filter(|&i| referenced[i]) {
        total += 1;
        agree += usize::from(dot(knn[i], mesh.normals[i]) > 0.0);
    }
    let agree = agree as f64 / total as f64;
    println!(
        "bunny.obj: kNN normals agree in sign with face normals at {:.3} %",
        100.0 * agree
    );
    assert!(agree > 0.98, "agreement {agree}");
}
