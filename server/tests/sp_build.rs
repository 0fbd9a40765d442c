//! Builder behaviour on synthetic clouds whose right answer is known: structure invariants,
//! the Mahalanobis split of Fig. 3.6, degenerate inputs, parameter validation, codebooks.

#[path = "sp_build/check.rs"]
mod check;

use cas_server::import::PointCloud;
use cas_server::sp::{
    BuildError, BuildParams, BuildProgress, SpTree, build_codebooks, build_tree, quant_params,
};
use check::{check_codebooks, check_tree};

fn no_progress(_: BuildProgress) {}

fn build(cloud: &PointCloud, params: &BuildParams) -> Result<SpTree, BuildError> {
    build_tree(cloud, params, &no_progress)
}

/// `n` points on a sphere of radius `r` (Fibonacci spiral), outward normals, colour by height.
fn sphere(n: usize, r: f32, centre: [f32; 3]) -> PointCloud {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let mut cloud = PointCloud::default();
    let mut colors = Vec::new();
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let ring = (1.0 - z * z).sqrt();
        let a = golden * i as f32;
        let normal = [ring * a.cos(), ring * a.sin(), z];
        cloud
            .positions
            .push([0, 1, 2].map(|k| centre[k] + r * normal[k]));
        cloud.normals.push(normal);
        colors.push([(127.5 * (z + 1.0)) as u8, 40, 200]);
    }
    cloud.colors = Some(colors);
    cloud
}

/// A grid on the plane z = 0 with upward normals, no colour.
fn plane(side: usize, spacing: f32) -> PointCloud {
    let mut cloud = PointCloud::default();
    for i in 0..side {
        for j in 0..side {
            cloud
                .positions
                .push([i as f32 * spacing, j as f32 * spacing, 0.0]);
            cloud.normals.push([0.0, 0.0, 1.0]);
        }
    }
    cloud
}

#[test]
fn sphere_tree_satisfies_invariants() {
    let cloud = sphere(20_000, 2.0, [1000.0, -50.0, 3.0]);
    let params = BuildParams::default();
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    let books = build_codebooks(&tree.nodes, params.codebook_sizes);
    check_codebooks(&books, params.codebook_sizes, true);
    // On a sphere every node's f_p³ is close to the outward radial direction of its mean.
    let leaf_normals_ok = (0..tree.len()).filter(|&i| tree.is_leaf(i)).all(|i| {
        (tree.nodes[i].mu_p - glam::Vec3::new(1000.0, -50.0, 3.0))
            .normalize()
            .dot(tree.nodes[i].frame_p[2])
            > 0.9
    });
    assert!(leaf_normals_ok);
}

#[test]
fn leaf_size_bounds_leaves() {
    let cloud = sphere(5_000, 1.0, [0.0; 3]);
    for leaf_size in [6, 30] {
        let params = BuildParams {
            leaf_size,
            ..BuildParams::default()
        };
        let tree = build(&cloud, &params).unwrap();
        check_tree(&cloud, &tree, &params);
        let smallest_internal = (0..tree.len())
            .filter(|&i| !tree.is_leaf(i))
            .map(|i| tree.point_count[i])
            .min();
        assert!(smallest_internal.unwrap() as usize >= leaf_size);
    }
}

#[test]
fn plane_nodes_are_flat_and_beta_keeps_them() {
    let cloud = plane(100, 0.01);
    let params = BuildParams::default();
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    assert!(cloud.colors.is_none() && tree.nodes.iter().all(|n| n.color.is_none()));
    let unshrunk = build(
        &cloud,
        &BuildParams {
            beta: false,
            ..params.clone()
        },
    )
    .unwrap();
    for (a, b) in tree.nodes.iter().zip(&unshrunk.nodes) {
        assert!(
            a.frame_p[2].z > 0.999,
            "flat node's f_p³ must be the plane normal"
        );
        // σ_n is at its floor on a flat plane, so β ≈ 1.
        assert!((a.sigma_p.x / b.sigma_p.x - 1.0).abs() < 1e-2);
    }
    let books = build_codebooks(&tree.nodes, [4096, 4096, 64]);
    check_codebooks(&books, [4096, 4096, 64], false);
    assert_eq!(books.sigma_n.len(), 1, "every σ_n is the floor");
}

#[test]
fn beta_shrinks_curved_nodes_within_eta0() {
    let cloud = sphere(4_000, 1.0, [0.0; 3]);
    let with = build(&cloud, &BuildParams::default()).unwrap();
    let without = build(
        &cloud,
        &BuildParams {
            beta: false,
            ..BuildParams::default()
        },
    )
    .unwrap();
    assert_eq!(
        with.point_count, without.point_count,
        "β must not change the partition"
    );
    let ratio0 = with.nodes[0].sigma_p.x / without.nodes[0].sigma_p.x;
    assert!(
        (0.5..0.6).contains(&ratio0),
        "the whole sphere has σ_n¹ > 1 rad: {ratio0}"
    );
    for (a, b) in with.nodes.iter().zip(&without.nodes) {
        let r = a.sigma_p.x / b.sigma_p.x;
        assert!((0.5 - 1e-6..=1.0 + 1e-6).contains(&r));
    }
}

#[test]
fn mahalanobis_separates_sphere_from_plane() {
    // Fig. 3.6: a ball resting just above a plane; the first split must not mix them.
    let mut cloud = plane(60, 0.05);
    let ball = sphere(3_600, 0.5, [1.5, 1.5, 0.55]);
    cloud.positions.extend(&ball.positions);
    cloud.normals.extend(&ball.normals);
    let params = BuildParams::default();
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    let c = tree.first_child[0] as usize;
    for child in [c, c + 1] {
        let on_plane = tree
            .points_of(child)
            .iter()
            .filter(|&&p| (p as usize) < 3_600)
            .count();
        let share = on_plane as f64 / tree.point_count[child] as f64;
        assert!(
            !(0.05..=0.95).contains(&share),
            "child {child} mixes plane and ball: {share}"
        );
    }
}

#[test]
fn degenerate_inputs_build() {
    let params = BuildParams::default();
    let same = PointCloud {
        positions: vec![[1.0, 2.0, 3.0]; 1000],
        normals: vec![[0.0, 1.0, 0.0]; 1000],
        ..Default::default()
    };
    let tree = build(&same, &params).unwrap();
    check_tree(&same, &tree, &params);
    assert_eq!(tree.len(), 1, "coincident points cannot be split");
    assert!(
        (tree.nodes[0].frame_p[2].y - 1.0).abs() < 1e-6,
        "three zero variances: z along the normal"
    );

    let line: Vec<[f32; 3]> = (0..500).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
    let line = PointCloud {
        normals: vec![[0.0, 0.6, 0.8]; 500],
        positions: line,
        ..Default::default()
    };
    let tree = build(&line, &params).unwrap();
    check_tree(&line, &tree, &params);
    for node in &tree.nodes {
        // Two zero variances: f¹ along the line, f³ towards the normal.
        assert!(node.frame_p[0].x.abs() > 0.999 && (node.frame_p[2].y - 0.6).abs() < 1e-4);
    }

    for n in [1, 2, 7] {
        let few = PointCloud {
            positions: (0..n).map(|i| [i as f32, 0.5, 0.0]).collect(),
            ..Default::default()
        };
        let tree = build(&few, &params).unwrap();
        check_tree(&few, &tree, &params);
        let books = build_codebooks(&tree.nodes, params.codebook_sizes);
        check_codebooks(&books, params.codebook_sizes, false);
    }

    // Duplicated points in two unequal heaps force the median fallback, which must terminate.
    let mut heaps = vec![[0.0f32, 0.0, 0.0]; 900];
    heaps.extend(vec![[1.0, 1.0, 1.0]; 40]);
    let heaps = PointCloud {
        positions: heaps,
        ..Default::default()
    };
    let tree = build(&heaps, &params).unwrap();
    check_tree(&heaps, &tree, &params);
}

#[test]
fn bad_inputs_are_errors() {
    let params = BuildParams::default();
    assert_eq!(
        build(&PointCloud::default(), &params).unwrap_err(),
        BuildError::Empty
    );
    let mut cloud = sphere(100, 1.0, [0.0; 3]);
    cloud.positions[17][1] = f32::NAN;
    assert_eq!(
        build(&cloud, &params).unwrap_err(),
        BuildError::NonFinitePosition { index: 17 }
    );
    let mut cloud = sphere(100, 1.0, [0.0; 3]);
    cloud.normals.pop();
    assert!(matches!(
        build(&cloud, &params),
        Err(BuildError::LengthMismatch {
            what: "normals",
            ..
        })
    ));
    let cloud = sphere(100, 1.0, [0.0; 3]);
    for leaf_size in [0, 5, 31] {
        let bad = BuildParams {
            leaf_size,
            ..params.clone()
        };
        assert_eq!(
            build(&cloud, &bad).unwrap_err(),
            BuildError::LeafSize(leaf_size)
        );
    }
    for sizes in [[0, 1, 1], [4097, 16, 16], [16, 16, 65]] {
        let bad = BuildParams {
            codebook_sizes: sizes,
            ..params.clone()
        };
        assert_eq!(
            build(&cloud, &bad).unwrap_err(),
            BuildError::CodebookSizes(sizes)
        );
    }
    // NaN normals are skipped, not fatal.
    let mut cloud = sphere(300, 1.0, [0.0; 3]);
    cloud.normals[3] = [f32::NAN; 3];
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
}

#[test]
fn codebooks_respect_sizes_and_colour_switch() {
    let cloud = sphere(30_000, 1.0, [0.0; 3]);
    let params = BuildParams {
        color: false,
        ..BuildParams::default()
    };
    let tree = build(&cloud, &params).unwrap();
    assert!(tree.nodes.iter().all(|n| n.color.is_none()));
    let books = build_codebooks(&tree.nodes, [64, 32, 8]);
    check_codebooks(&books, [64, 32, 8], false);
    assert!(
        books.sigma_p.len() > 48,
        "σ_p classes should be nearly all used: {}",
        books.sigma_p.len()
    );

    let tree = build(&cloud, &BuildParams::default()).unwrap();
    let books = build_codebooks(&tree.nodes, [4096, 4096, 64]);
    check_codebooks(&books, [4096, 4096, 64], true);
    assert!(books.sigma_p.len() > 1000);
}

#[test]
fn quant_box_covers_points_and_means() {
    let mut cloud = sphere(2_000, 3.0, [10.0, 20.0, 30.0]);
    cloud.offset = [1e6, 2e6, 0.5];
    let tree = build(&cloud, &BuildParams::default()).unwrap();
    let q = quant_params(&cloud, &tree);
    assert_eq!(q.offset, cloud.offset);
    for p in cloud
        .positions
        .iter()
        .copied()
        .chain(tree.nodes.iter().map(|n| n.mu_p.to_array()))
    {
        assert!((0..3).all(|k| q.bbox_min[k] <= p[k] && p[k] <= q.bbox_max[k]));
    }
    assert!((q.bbox_max[2] - 33.0).abs() < 1e-2 && (q.bbox_min[2] - 27.0).abs() < 1e-2);
}

#[test]
fn progress_reaches_the_totals() {
    use std::sync::Mutex;
    let cloud = sphere(10_000, 1.0, [0.0; 3]);
    let last = Mutex::new(Vec::new());
    let tree = build_tree(&cloud, &BuildParams::default(), &|p| {
        last.lock().unwrap().push(p)
    })
    .unwrap();
    let reports = last.into_inner().unwrap();
    assert!(
        reports
            .iter()
            .any(|p| p.done == 10_000 && p.total == 10_000)
    );
    assert!(
        reports
            .iter()
            .any(|p| p.done == tree.len() as u64 && p.total == tree.len() as u64)
    );
}

/// The octree hierarchy of Table 6.3 satisfies the same invariants, and its splits are cell
/// midpoints: the two children of the root part at the bounding cube's centre along x.
#[test]
fn octree_tree_satisfies_invariants_and_splits_at_midpoints() {
    let cloud = sphere(20_000, 2.0, [10.0, -5.0, 3.0]);
    let params = BuildParams {
        hierarchy: cas_server::sp::Hierarchy::Octree,
        ..BuildParams::default()
    };
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    let c = tree.first_child[0] as usize;
    let x = |node: usize| {
        tree.points_of(node)
            .iter()
            .map(|&i| cloud.positions[i as usize][0])
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    assert!(
        x(c).1 < 10.0 && x(c + 1).0 >= 10.0,
        "{:?} {:?}",
        x(c),
        x(c + 1)
    );
    // A different tree from the 2-means one over the same points.
    let two_means = build(&cloud, &BuildParams::default()).unwrap();
    assert_ne!(tree.len(), two_means.len());
}

/// A dense plane with a few stray points strewn far apart beside it (like foliage or spray in
/// a scan): the strays end in leaves of their own, so none is drawn as one wide Gaussian
/// across the empty space; the plane's leaves are what they would be without the strays.
#[test]
fn sparse_leaves_are_split_down_to_their_points() {
    let dense = plane(64, 1.0);
    let mut cloud = dense.clone();
    // 12 strays 20 units apart on a line off the plane's edge: about 40× the plane's spacing
    // for a leaf of them (the limit is 4× the median leaf's).
    let strays: Vec<[f32; 3]> = (0..12)
        .map(|i| [80.0 + 20.0 * i as f32, 30.0, 5.0])
        .collect();
    for &p in &strays {
        cloud.positions.push(p);
        cloud.normals.push([0.0, 0.0, 1.0]);
    }
    let params = BuildParams::default();
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    let first_stray = dense.positions.len() as u32;
    for i in 0..tree.len() {
        let points = tree.points_of(i);
        let holds_stray = points.iter().any(|&p| p >= first_stray);
        if tree.is_leaf(i) && holds_stray {
            assert_eq!(points.len(), 1, "leaf {i} holds {points:?}");
        }
    }
    // The plane's leaves are not fragmented: none is sparse, so each keeps several points,
    // and alone the plane gets as many leaves as its 2-means tree makes anyway.
    for i in 0..tree.len() {
        let points = tree.points_of(i);
        if tree.is_leaf(i) && points.iter().all(|&p| p < first_stray) {
            assert!(points.len() >= 2, "plane leaf {i} holds {points:?}");
        }
    }
    let plane_tree = build(&dense, &params).unwrap();
    let leaves = (0..plane_tree.len())
        .filter(|&i| plane_tree.is_leaf(i))
        .count();
    assert!(
        (0..plane_tree.len()).all(|i| !plane_tree.is_leaf(i) || plane_tree.point_count[i] >= 2)
            && leaves < dense.positions.len() / 4,
        "{leaves} leaves"
    );
}

/// The octree of Table 6.3's comparison keeps its plain leaf rule.
#[test]
fn octree_leaves_are_not_split_for_sparseness() {
    let mut cloud = plane(32, 1.0);
    for i in 0..8 {
        cloud.positions.push([60.0 + 25.0 * i as f32, 10.0, 0.0]);
        cloud.normals.push([0.0, 0.0, 1.0]);
    }
    let params = BuildParams {
        hierarchy: cas_server::sp::Hierarchy::Octree,
        ..BuildParams::default()
    };
    let tree = build(&cloud, &params).unwrap();
    check_tree(&cloud, &tree, &params);
    let first_stray = 32 * 32;
    // The first midpoint split (x = 117.5) leaves the five strays right of it in one leaf.
    assert!(
        (0..tree.len()).any(|i| tree.is_leaf(i)
            && tree
                .points_of(i)
                .iter()
                .filter(|&&p| p >= first_stray)
                .count()
                >= 2),
        "the octree split its strays apart"
    );
}
