//! Invariants every built tree must satisfy, shared by the synthetic and the real-data tests.

use cas_protocol::node_id::MAX_DEPTH;
use cas_protocol::{Codebooks, SpNode};
use cas_server::import::PointCloud;
use cas_server::sp::{BuildParams, SpTree};
use glam::Vec3;

/// Checks structure (BFS order, counts, permutation, balance, depth) and every node's
/// statistics against its own points. Panics with the first violation.
pub fn check_tree(cloud: &PointCloud, tree: &SpTree, params: &BuildParams) {
    let n = cloud.positions.len();
    let m = tree.nodes.len();
    assert!(m > 0);
    for len in [
        tree.first_child.len(),
        tree.parent.len(),
        tree.point_count.len(),
        tree.point_start.len(),
    ] {
        assert_eq!(len, m);
    }
    let mut seen = vec![false; n];
    assert_eq!(tree.point_order.len(), n);
    for &p in &tree.point_order {
        assert!(
            !std::mem::replace(&mut seen[p as usize], true),
            "point {p} listed twice"
        );
    }
    assert_eq!(
        (
            tree.parent[0],
            tree.point_start[0],
            tree.point_count[0] as usize
        ),
        (u32::MAX, 0, n)
    );

    let depths = tree.depths();
    let mut in_leaves = 0usize;
    for i in 0..m {
        assert!(depths[i] <= MAX_DEPTH);
        if i > 0 {
            assert!(depths[i] >= depths[i - 1], "not breadth-first at {i}");
            let p = tree.parent[i] as usize;
            assert!(
                p < i
                    && (tree.first_child[p] as usize == i || tree.first_child[p] as usize + 1 == i)
            );
        }
        let count = tree.point_count[i];
        if tree.is_leaf(i) {
            in_leaves += count as usize;
            if count as usize >= params.leaf_size {
                // Only a node whose points coincide may stay large.
                let first = cloud.positions[tree.points_of(i)[0] as usize];
                assert!(
                    tree.points_of(i)
                        .iter()
                        .all(|&p| cloud.positions[p as usize] == first),
                    "big leaf {i}"
                );
            }
        } else {
            let c = tree.first_child[i] as usize;
            assert!(c > i && c + 1 < m);
            assert_eq!(
                (tree.parent[c] as usize, tree.parent[c + 1] as usize),
                (i, i)
            );
            let (a, b) = (tree.point_count[c], tree.point_count[c + 1]);
            assert_eq!(a + b, count, "children of {i} do not add up");
            assert_eq!(tree.point_start[c], tree.point_start[i]);
            assert_eq!(tree.point_start[c + 1], tree.point_start[i] + a);
            // 2-means splits are balanced (§3.2.1); octree cells are not.
            let share = f64::from(a) / f64::from(count);
            assert!(
                params.hierarchy == cas_server::sp::Hierarchy::Octree
                    || (0.3..=0.7).contains(&share),
                "split of node {i} is {share:.3}"
            );
        }
        check_node(cloud, tree, i);
    }
    assert_eq!(in_leaves, n, "leaves do not hold every point once");
}

fn check_node(cloud: &PointCloud, tree: &SpTree, i: usize) {
    let node: &SpNode = &tree.nodes[i];
    let s = node.sigma_p;
    assert!(
        s.x >= s.y && s.y >= s.z && s.z > 0.0 && s.x.is_finite(),
        "σ_p of {i}: {s}"
    );
    let sn = node.sigma_n;
    assert!(
        sn.x >= sn.y && sn.y > 0.0 && sn.x.is_finite(),
        "σ_n of {i}: {sn}"
    );
    check_frame(&node.frame_p, i);
    check_frame(&node.frame_n, i);
    assert!(
        node.frame_p[2].dot(node.frame_n[2]) >= -1e-5,
        "f_p³ against the normal at {i}"
    );

    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for &p in tree.points_of(i) {
        let p = Vec3::from_array(cloud.positions[p as usize]);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let slack = 1e-5 * (hi - lo).length() + 1e-6 * hi.abs().max(lo.abs()).max_element();
    let mu = node.mu_p;
    assert!(
        mu.cmpge(lo - slack).all() && mu.cmple(hi + slack).all(),
        "μ_p of {i} outside its points"
    );

    match (&cloud.colors, node.color) {
        (Some(_), Some(c)) => {
            let sc = c.sigma_c;
            assert!(sc.x >= sc.y && sc.y >= sc.z && sc.z > 0.0, "σ_c of {i}");
            assert!(c.mu_c.cmpge(Vec3::ZERO).all() && c.mu_c.cmple(Vec3::ONE).all());
            check_frame(&c.frame_c, i);
        }
        (None, None) => {}
        (Some(_), None) => {} // colour turned off
        (None, Some(_)) => panic!("node {i} has colour the cloud lacks"),
    }
}

fn check_frame(f: &[Vec3; 3], i: usize) {
    for k in 0..3 {
        assert!(
            (f[k].length() - 1.0).abs() < 1e-4,
            "frame of {i} not unit: {f:?}"
        );
        assert!(
            f[k].dot(f[(k + 1) % 3]).abs() < 1e-4,
            "frame of {i} not orthogonal: {f:?}"
        );
    }
    assert!(
        (f[0].cross(f[1]) - f[2]).length() < 1e-4,
        "frame of {i} left-handed: {f:?}"
    );
}

/// Codebook sizes within the requested ones, entries positive, finite and descending.
pub fn check_codebooks(books: &Codebooks, sizes: [usize; 3], has_color: bool) {
    assert!(!books.sigma_p.is_empty() && books.sigma_p.len() <= sizes[0]);
    assert!(!books.sigma_n.is_empty() && books.sigma_n.len() <= sizes[1]);
    assert!(books.sigma_c.len() <= sizes[2]);
    assert_eq!(books.sigma_c.is_empty(), !has_color);
    let descending = |v: &[f32]| {
        v.windows(2).all(|w| w[0] >= w[1]) && v.iter().all(|x| x.is_finite() && *x > 0.0)
    };
    assert!(books.sigma_p.iter().all(|c| descending(c)));
    assert!(books.sigma_n.iter().all(|c| descending(c)));
    assert!(books.sigma_c.iter().all(|c| descending(c)));
}
