//! Consistent patch orientation. The Newell teaset files do not orient their patches alike:
//! S_u × S_v faces out on some and in on others (about half of the teapot). DP normals,
//! coarse-node mean normals and the server's normal cones need one orientation, so:
//!
//! 1. patches that share a boundary curve (the same four control points) must run along it in
//!    opposite directions; a breadth-first walk over shared edges flips (transposes) patches to
//!    make it so (an edge shared in a non-orientable way keeps the first choice);
//! 2. each connected group is then flipped as a whole if the signed volume its tessellation
//!    encloses about the group's centroid is negative (normals facing in).
//!
//! Flipping transposes the control grid (u ↔ v), which negates S_u × S_v and keeps the surface.

use std::collections::{HashMap, VecDeque};

use glam::DVec3;

use super::bezier::BezierPatch;
use super::bpt::PatchSet;

/// Control-point indices of the four boundary curves, counter-clockwise in (u, v) (the order
/// the boundary of an S_u × S_v-oriented patch runs).
const BOUNDARY: [[usize; 4]; 4] = [
    [0, 4, 8, 12],
    [12, 13, 14, 15],
    [15, 11, 7, 3],
    [3, 2, 1, 0],
];

type EdgeKey = [u64; 12];

fn edge_key(patch: &BezierPatch, edge: &[usize; 4]) -> (EdgeKey, EdgeKey) {
    let mut forward = [0u64; 12];
    for (k, &i) in edge.iter().enumerate() {
        for axis in 0..3 {
            // +0.0 and −0.0 are the same point.
            forward[3 * k + axis] = (patch.control[i][axis] + 0.0).to_bits();
        }
    }
    let mut reverse = [0u64; 12];
    for k in 0..4 {
        reverse[3 * k..3 * k + 3].copy_from_slice(&forward[3 * (3 - k)..3 * (3 - k) + 3]);
    }
    (forward, reverse)
}

fn transposed(patch: &BezierPatch) -> BezierPatch {
    let mut control = patch.control;
    for r in 0..4 {
        for c in 0..4 {
            control[4 * r + c] = patch.control[4 * c + r];
        }
    }
    BezierPatch { control }
}

/// Returns the re-oriented patches and how many were flipped.
pub fn orient_patches(set: &PatchSet) -> (PatchSet, usize) {
    let n = set.patches.len();
    // Canonical edge key → (patch, runs forward along the canonical order).
    let mut edges: HashMap<EdgeKey, Vec<(usize, bool)>> = HashMap::new();
    for (p, patch) in set.patches.iter().enumerate() {
        for edge in &BOUNDARY {
            let (forward, reverse) = edge_key(patch, edge);
            if forward == reverse || forward[..3] == forward[9..] {
                continue; // collapsed to a point: says nothing about orientation
            }
            let canonical_forward = forward <= reverse;
            edges
                .entry(if canonical_forward { forward } else { reverse })
                .or_default()
                .push((p, canonical_forward));
        }
    }
    let mut links: Vec<Vec<(usize, bool)>> = vec![Vec::new(); n];
    for sharing in edges.values() {
        for (i, &(a, fa)) in sharing.iter().enumerate() {
            for &(b, fb) in &sharing[i + 1..] {
                // Same direction along the shared curve means opposite orientations.
                links[a].push((b, fa == fb));
                links[b].push((a, fa == fb));
            }
        }
    }
    let mut flip: Vec<Option<bool>> = vec![None; n];
    let mut patches = set.patches.clone();
    let mut flipped = 0;
    for start in 0..n {
        if flip[start].is_some() {
            continue;
        }
        flip[start] = Some(false);
        let mut group = vec![start];
        let mut queue = VecDeque::from([start]);
        while let Some(p) = queue.pop_front() {
            let mine = flip[p].unwrap_or(false);
            for &(q, differs) in &links[p] {
                if flip[q].is_none() {
                    flip[q] = Some(mine ^ differs);
                    group.push(q);
                    queue.push_back(q);
                }
            }
        }
        let oriented = |p: usize| {
            if flip[p] == Some(true) {
                transposed(&set.patches[p])
            } else {
                set.patches[p]
            }
        };
        let flip_group = signed_volume(group.iter().map(|&p| oriented(p))) < 0.0;
        for &p in &group {
            let out = if flip_group {
                transposed(&oriented(p))
            } else {
                oriented(p)
            };
            flipped += usize::from(out != set.patches[p]);
            patches[p] = out;
        }
    }
    (PatchSet { patches }, flipped)
}

/// Signed volume enclosed by the 8 × 8 tessellations of `patches` about their centroid.
fn signed_volume(patches: impl Iterator<Item = BezierPatch> + Clone) -> f64 {
    const N: usize = 8;
    let grid = |patch: &BezierPatch| -> Vec<DVec3> {
        (0..=N)
            .flat_map(|i| (0..=N).map(move |j| (i, j)))
            .map(|(i, j)| patch.position(i as f64 / N as f64, j as f64 / N as f64))
            .collect()
    };
    let grids: Vec<Vec<DVec3>> = patches.map(|p| grid(&p)).collect();
    let count = grids.iter().map(Vec::len).sum::<usize>().max(1) as f64;
    let centroid = grids.iter().flatten().sum::<DVec3>() / count;
    let mut volume = 0.0;
    for g in &grids {
        let at = |i: usize, j: usize| g[i * (N + 1) + j] - centroid;
        for i in 0..N {
            for j in 0..N {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                volume += a.dot(b.cross(c)) + a.dot(c.cross(d));
            }
        }
    }
    volume / 6.0
}
