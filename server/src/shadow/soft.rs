//! Soft shadows from a spherical light (§7.3, Fig 7.4): the fraction of the light's sample
//! points visible from a query point. Subtrees are pruned by the light-cone test, the
//! per-ray tests run only at leaves and flat nodes and only for rays not yet occluded, and the
//! walk ends once every ray is.

use glam::Vec3;

use super::hard;
use super::occluder::OccluderTree;
use super::{MAX_LIGHT_SAMPLES, ShadowParams, TAU_D};

/// Which of up to [`MAX_LIGHT_SAMPLES`] light rays are still unoccluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RayMask([u64; MAX_LIGHT_SAMPLES / 64]);

impl RayMask {
    /// The first `count` rays set (`count` ≤ [`MAX_LIGHT_SAMPLES`]).
    pub fn all(count: usize) -> Self {
        let mut bits = [0u64; MAX_LIGHT_SAMPLES / 64];
        for (k, word) in bits.iter_mut().enumerate() {
            let from = k * 64;
            let n = count.saturating_sub(from).min(64);
            *word = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        }
        Self(bits)
    }

    pub fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|&w| w == 0)
    }

    fn clear(&mut self, k: usize) {
        self.0[k / 64] &= !(1u64 << (k % 64));
    }

    fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.0.iter().enumerate().flat_map(|(w, &word)| {
            (0..64)
                .filter(move |b| word >> b & 1 == 1)
                .map(move |b| w * 64 + b)
        })
    }
}

/// The light as seen from one query point.
pub struct LightView<'a> {
    pub centre: Vec3,
    pub radius_m: f32,
    /// The sample points on the light's sphere, world positions.
    pub samples: &'a [Vec3],
}

/// Clears from `mask` every ray the subtree of `node` occludes. `tests` counts cylinder and
/// ray tests alike.
fn occlude_subtree(
    tree: &OccluderTree,
    params: &ShadowParams,
    p: Vec3,
    light: &LightView,
    node: u32,
    mask: &mut RayMask,
    tests: &mut u64,
) {
    let leaf = tree.is_leaf(node);
    let reach = tree.reach(node, params.bound);
    let inside = tree.contains(node, p, reach);
    if leaf && inside {
        // The query point's own surface: every ray's metric is ∞ (§7.3).
        return;
    }
    *tests += 1;
    if !inside && !tree.cone_hits(node, p, light.centre, light.radius_m, reach) {
        return;
    }
    if leaf || (!inside && tree.confidence(node) <= params.tau_c) {
        let rays: Vec<usize> = mask.ones().collect();
        for k in rays {
            *tests += 1;
            let d = tree.ray_metric(node, p, light.samples[k], reach);
            let occluded = if leaf {
                d <= TAU_D
            } else {
                hard::flat_occluder(tree, params, node, d)
            };
            if occluded {
                mask.clear(k);
            }
        }
        // A flat node decides the rays through its core; the rest are its children's.
        if leaf || mask.is_empty() {
            return;
        }
    }
    let Some([a, b]) = tree.children(node) else {
        return;
    };
    // Nearer child first: the one whose mean is closer to the light axis is likelier to hold
    // an occluder (a Euclidean proxy, so the ordering costs no ray test).
    let axis_distance = |n: u32| {
        let rel = tree.mean(n) - p;
        let u = (light.centre - p).normalize_or_zero();
        (rel - u * rel.dot(u)).length_squared()
    };
    let (first, second) = if axis_distance(a) <= axis_distance(b) {
        (a, b)
    } else {
        (b, a)
    };
    occlude_subtree(tree, params, p, light, first, mask, tests);
    if !mask.is_empty() {
        occlude_subtree(tree, params, p, light, second, mask, tests);
    }
}

/// The visible share of `light`'s `count` sample rays from `p` (the point of `query`), walking the
/// sibling subtrees on its path to the root until every ray is occluded.
pub fn visible_fraction(
    tree: &OccluderTree,
    params: &ShadowParams,
    query: u32,
    p: Vec3,
    light: &LightView,
    tests: &mut u64,
) -> f32 {
    let count = light.samples.len();
    if count == 0 {
        return 1.0;
    }
    let mut mask = RayMask::all(count);
    let mut node = query;
    while let Some(sibling) = tree.sibling(node) {
        occlude_subtree(tree, params, p, light, sibling, &mut mask, tests);
        if mask.is_empty() {
            return 0.0;
        }
        node = match tree.parent(node) {
            Some(parent) => parent,
            None => break,
        };
    }
    mask.count() as f32 / count as f32
}
