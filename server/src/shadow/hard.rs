//! Hard shadows (Fig 7.3): `IsSubtreeOccluding`, nearer child first, and `IsShadowed` over
//! every sibling subtree on the path to the root, with the last-occluder cache.

use glam::Vec3;

use super::occluder::OccluderTree;
use super::{ShadowParams, TAU_D};

/// `IsSubtreeOccluding(p, n, l)` for a node whose distance metric `d` is already known: the
/// occluder found, if any. `tests` counts statistical-point–light-ray tests.
fn subtree_occluder(
    tree: &OccluderTree,
    params: &ShadowParams,
    p: Vec3,
    l: Vec3,
    node: u32,
    d: f32,
    tests: &mut u64,
) -> Option<u32> {
    let Some([a, b]) = tree.children(node) else {
        return (d <= TAU_D).then_some(node);
    };
    if d > tree.reach(node, params.bound) {
        return None;
    }
    if flat_occluder(tree, params, node, d) {
        return Some(node);
    }
    let da = tree.ray_metric(a, p, l, tree.reach(a, params.bound));
    let db = tree.ray_metric(b, p, l, tree.reach(b, params.bound));
    *tests += 2;
    let ((first, d_first), (second, d_second)) = if da <= db {
        ((a, da), (b, db))
    } else {
        ((b, db), (a, da))
    };
    subtree_occluder(tree, params, p, l, first, d_first, tests)
        .or_else(|| subtree_occluder(tree, params, p, l, second, d_second, tests))
}

/// Line 5 of `IsSubtreeOccluding`: an inner node flat enough (c(n) ≤ τ_c) occludes a ray
/// passing within `tau_flat` of it. d = 0 means the segment starts (or ends) inside the node:
/// look inside it rather than call a flat node an occluder of the surface it is part of.
pub(super) fn flat_occluder(tree: &OccluderTree, params: &ShadowParams, node: u32, d: f32) -> bool {
    d > 0.0 && d <= params.tau_flat && tree.confidence(node) <= params.tau_c
}

/// Whether `o`, already known to occlude some query, occludes this segment on its own.
fn direct_occluder(tree: &OccluderTree, params: &ShadowParams, o: u32, d: f32) -> bool {
    if tree.is_leaf(o) {
        d <= TAU_D
    } else {
        flat_occluder(tree, params, o, d)
    }
}

/// `IsShadowed(n, l)`: whether the segment from `p` (the query node's point, see
/// [`super::query_point`]) to the light point `l` is occluded by the subtrees hanging off `query`'s path to the root. `cache` holds the last
/// occluder found and is tried first (nodes on the query's own path are skipped: they contain
/// it).
pub fn is_shadowed(
    tree: &OccluderTree,
    params: &ShadowParams,
    query: u32,
    p: Vec3,
    l: Vec3,
    cache: &mut Option<u32>,
    tests: &mut u64,
) -> bool {
    if params.occluder_cache
        && let Some(o) = *cache
        && !tree.related(o, query)
    {
        *tests += 1;
        if direct_occluder(
            tree,
            params,
            o,
            tree.ray_metric(o, p, l, tree.reach(o, params.bound)),
        ) {
            return true;
        }
    }
    let mut node = query;
    while let Some(sibling) = tree.sibling(node) {
        *tests += 1;
        let d = tree.ray_metric(sibling, p, l, tree.reach(sibling, params.bound));
        if let Some(o) = subtree_occluder(tree, params, p, l, sibling, d, tests) {
            *cache = Some(o);
            return true;
        }
        node = match tree.parent(node) {
            Some(parent) => parent,
            None => break,
        };
    }
    false
}
