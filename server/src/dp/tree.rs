//! Spatial hierarchy over the simplified DPs, so the streaming server can cull and refine them
//! as it does statistical points. A full binary tree in breadth-first order (the layout of
//! [`crate::sp::SpTree`]: the children of node i are `first_child[i]` and `first_child[i] + 1`,
//! and internal nodes' first children are 1, 3, 5, …). Splits are at the median of the DP
//! centres along their principal axis (balanced, deterministic).
//!
//! Every node's record is a DP: a leaf is one simplified DP; an internal node is a coarse DP
//! fitted to its subtree — position of the subtree DP nearest the area-weighted centroid,
//! normal the area-weighted mean normal, curvature tensor fitted by least squares to the
//! subtree's centres (heights) and normals (slopes) on that tangent plane, rectangle the
//! smallest one holding every subtree rectangle corner. Drawing a cut of the tree thus draws
//! the surface at that level of detail. Per node the server also gets a bounding sphere (around
//! the node's DP position) and a normal cone (around its normal) of the whole subtree.

use std::collections::VecDeque;

use cas_protocol::dp::DpNode;
use glam::{DVec3, Vec3};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::frame::principal_from_tensor;

/// The DP hierarchy in breadth-first order (index 0 = root).
#[derive(Clone, Debug, Default)]
pub struct DpTree {
    /// Leaves: the simplified DPs; internal nodes: coarse DPs of their subtree.
    pub nodes: Vec<DpNode>,
    /// One colour per node (internal nodes: the subtree's area-weighted mean).
    pub colors: Option<Vec<[u8; 3]>>,
    /// Index of the first child; 0 for a leaf.
    pub first_child: Vec<u32>,
    /// Index of the parent; `u32::MAX` for the root.
    pub parent: Vec<u32>,
    /// Leaf DPs under each node.
    pub leaf_count: Vec<u32>,
    /// Radius of a sphere around `nodes[i].position` holding the subtree's surface patches.
    pub bound_radius: Vec<f32>,
    /// Half angle (radians) of a cone around `nodes[i].normal()` holding every normal of the
    /// subtree's patches (eq. 5.3 over each rectangle included).
    pub cone_half_angle: Vec<f32>,
}

impl DpTree {
    pub fn is_leaf(&self, i: usize) -> bool {
        self.first_child[i] == 0
    }

    /// The leaf DPs (the simplified set), in tree order.
    pub fn leaves(&self) -> impl Iterator<Item = &DpNode> {
        self.nodes
            .iter()
            .enumerate()
            .filter(|(i, _)| self.is_leaf(*i))
            .map(|(_, n)| n)
    }
}

/// Builds the tree over `leaves` (with their colours).
pub fn build_tree(leaves: &[DpNode], colors: Option<&[[u8; 3]]>, flat_curvature: f64) -> DpTree {
    let count = leaves.len();
    let mut tree = DpTree::default();
    if count == 0 {
        return tree;
    }
    let mut order: Vec<u32> = (0..count as u32).collect();
    let mut ranges: Vec<(usize, usize)> = Vec::with_capacity(2 * count);
    let mut queue = VecDeque::from([(0usize, count, u32::MAX)]);
    while let Some((start, end, parent)) = queue.pop_front() {
        let index = ranges.len();
        ranges.push((start, end));
        tree.parent.push(parent);
        if end - start == 1 {
            tree.first_child.push(0);
            continue;
        }
        let first_child = ranges.len() + queue.len();
        tree.first_child.push(first_child as u32);
        let mid = split(leaves, &mut order[start..end]) + start;
        queue.push_back((start, mid, index as u32));
        queue.push_back((mid, end, index as u32));
    }
    let slice = |(s, e): (usize, usize)| order[s..e].iter().map(|&i| &leaves[i as usize]);
    tree.nodes = ranges
        .iter()
        .map(|&r| {
            if r.1 - r.0 == 1 {
                leaves[order[r.0] as usize]
            } else {
                coarse_dp(slice(r), flat_curvature)
            }
        })
        .collect();
    tree.colors = colors.map(|c| {
        ranges
            .iter()
            .map(|&(s, e)| mean_color(&order[s..e], leaves, c))
            .collect()
    });
    compute_bounds(&mut tree);
    tree
}

/// Median split along the principal axis of the DP centres; returns the split offset.
fn split(leaves: &[DpNode], order: &mut [u32]) -> usize {
    let n = order.len() as f64;
    let mean = order
        .iter()
        .map(|&i| leaves[i as usize].position.as_dvec3())
        .sum::<DVec3>()
        / n;
    let mut cov = Matrix3::<f64>::zeros();
    for &i in order.iter() {
        let d = leaves[i as usize].position.as_dvec3() - mean;
        let d = Vector3::new(d.x, d.y, d.z);
        cov += d * d.transpose();
    }
    let eigen = SymmetricEigen::new(cov);
    let k = eigen.eigenvalues.imax();
    let axis = DVec3::new(
        eigen.eigenvectors[(0, k)],
        eigen.eigenvectors[(1, k)],
        eigen.eigenvectors[(2, k)],
    );
    let mid = order.len() / 2;
    let key = |i: &u32| leaves[*i as usize].position.as_dvec3().dot(axis);
    order.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
    mid
}

fn area(node: &DpNode) -> f64 {
    (4.0 * f64::from(node.half_extent[0]) * f64::from(node.half_extent[1])).max(1e-30)
}

/// The coarse DP of a subtree (see the module doc).
fn coarse_dp<'a>(leaves: impl Iterator<Item = &'a DpNode> + Clone, flat_curvature: f64) -> DpNode {
    let total: f64 = leaves.clone().map(area).sum();
    let centroid = leaves
        .clone()
        .map(|l| l.position.as_dvec3() * area(l))
        .sum::<DVec3>()
        / total;
    let mean_normal = leaves
        .clone()
        .map(|l| l.normal().as_dvec3() * area(l))
        .sum::<DVec3>();
    let normal = mean_normal.try_normalize().unwrap_or(DVec3::Z);
    let origin = leaves
        .clone()
        .map(|l| l.position.as_dvec3())
        .min_by(|a, b| {
            a.distance_squared(centroid)
                .total_cmp(&b.distance_squared(centroid))
        })
        .unwrap_or(centroid);
    let (e1, e2) = normal.any_orthonormal_pair();
    // Least squares for II = [[a, b], [b, c]]: heights ½ xᵀ II x = h (divided by |x| so all
    // rows are slopes) and slopes II x = −(n·e1, n·e2) / (n·n̂).
    let mut ata = Matrix3::<f64>::zeros();
    let mut aty = Vector3::<f64>::zeros();
    let mut add = |row: Vector3<f64>, rhs: f64| {
        ata += row * row.transpose();
        aty += row * rhs;
    };
    for leaf in leaves.clone() {
        let d = leaf.position.as_dvec3() - origin;
        let (x, y, h) = (d.dot(e1), d.dot(e2), d.dot(normal));
        let r = (x * x + y * y).sqrt();
        if r > 0.0 {
            add(Vector3::new(0.5 * x * x, x * y, 0.5 * y * y) / r, h / r);
        }
        let n = leaf.normal().as_dvec3();
        let nz = n.dot(normal);
        if nz > 0.2 {
            add(Vector3::new(x, y, 0.0), -n.dot(e1) / nz);
            add(Vector3::new(0.0, x, y), -n.dot(e2) / nz);
        }
    }
    let tensor = ata
        .cholesky()
        .map(|c| c.solve(&aty))
        .map(|x| [x[0], x[1], x[2]])
        .unwrap_or([0.0; 3]);
    let tensor = if tensor.iter().all(|v| v.is_finite()) {
        tensor
    } else {
        [0.0; 3]
    };
    let principal = principal_from_tensor(e1, e2, normal, tensor, flat_curvature);
    let (dir_u, dir_v) = (principal.dir_u, principal.dir_v);
    // A near-singular fit (leaves almost on a line, as along the teacup's rim) can give
    // curvatures past f32's range; a coarse surface bends no more than its most curved leaf.
    let most_curved = leaves
        .clone()
        .map(|l| f64::from(l.lambda_u.abs().max(l.lambda_v.abs())))
        .fold(0.0f64, f64::max);
    let bounded = |lambda: f64| lambda.clamp(-most_curved, most_curved);
    let mut half = [0.0f64; 2];
    for leaf in leaves {
        for corner in leaf.corners() {
            let d = corner.as_dvec3() - origin;
            half[0] = half[0].max(d.dot(dir_u).abs());
            half[1] = half[1].max(d.dot(dir_v).abs());
        }
    }
    DpNode {
        position: origin.as_vec3(),
        dir_u: dir_u.as_vec3(),
        dir_v: dir_v.as_vec3(),
        lambda_u: bounded(principal.lambda_u) as f32,
        lambda_v: bounded(principal.lambda_v) as f32,
        half_extent: half.map(|h| h as f32),
    }
}

fn mean_color(order: &[u32], leaves: &[DpNode], colors: &[[u8; 3]]) -> [u8; 3] {
    let mut sum = [0.0f64; 3];
    let mut total = 0.0;
    for &i in order {
        let w = area(&leaves[i as usize]);
        for (s, c) in sum.iter_mut().zip(colors[i as usize]) {
            *s += w * f64::from(c);
        }
        total += w;
    }
    sum.map(|s| (s / total).round().clamp(0.0, 255.0) as u8)
}

/// Fills `leaf_count`, `bound_radius` and `cone_half_angle` (covering the node's own patch
/// and every leaf patch below it) from `nodes` and the topology
/// (bottom-up, so it also works on a decoded tree).
pub fn compute_bounds(tree: &mut DpTree) {
    let n = tree.nodes.len();
    tree.leaf_count = vec![0; n];
    tree.bound_radius = vec![0.0; n];
    tree.cone_half_angle = vec![0.0; n];
    // Each node's leaves, gathered children-first (reverse BFS order visits children first).
    let mut leaf_lists: Vec<Vec<u32>> = vec![Vec::new(); n];
    for i in (0..n).rev() {
        let list = if tree.first_child[i] == 0 {
            vec![i as u32]
        } else {
            let c = tree.first_child[i] as usize;
            let mut list = std::mem::take(&mut leaf_lists[c]);
            list.append(&mut std::mem::take(&mut leaf_lists[c + 1]));
            list
        };
        let node = tree.nodes[i];
        let normal: Vec3 = node.normal();
        // The node's own patch too: a coarse DP's rectangle and curvature may reach beyond its
        // leaves', and a client culls the DP it draws by its own patch.
        let (mut radius, mut cone) = node.patch_reach();
        for &l in &list {
            let leaf = &tree.nodes[l as usize];
            let (reach, spread) = leaf.patch_reach();
            radius = radius.max(leaf.position.distance(node.position) + reach);
            cone = cone.max(normal.dot(leaf.normal()).clamp(-1.0, 1.0).acos() + spread);
        }
        tree.leaf_count[i] = list.len() as u32;
        tree.bound_radius[i] = radius;
        tree.cone_half_angle[i] = cone.min(std::f32::consts::PI);
        // Children's lists are consumed; keep this one for the parent.
        leaf_lists[i] = list;
    }
}
