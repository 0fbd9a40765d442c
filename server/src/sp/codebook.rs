//! Classification (§4.2.1): k-means over the σ_p, σ_n and σ_c vectors of all nodes gives the
//! codebooks whose indices the 12/12/6-bit class fields of a node store.
//!
//! Clustering runs on ln σ: σ_p spans orders of magnitude between the root and the leaves, and
//! what matters when a node is drawn is the relative error of its widths, so a class should
//! cover a range of constant ratio, not of constant difference. Class centres are therefore
//! geometric means. Seeding takes evenly spaced samples along a Morton curve (deterministic and
//! O(n log n)), followed by a few Lloyd passes whose assignment uses a k-d tree over the centres. Above
//! `64·k` nodes, a regular stride subsample trains the centres (plenty per class, and it keeps
//! ~1.5 M nodes to about a second).
//!
//! k-means minimises the *total* error, so the few nodes at the top of the tree (the root's
//! σ_p is the model's size, far from every other node's) share a class with many smaller ones
//! and decode much too small: their spheres stop bounding their subtrees and their culling and
//! screen-size tests go wrong. So a quarter of the classes is held back for coverage: after
//! Lloyd, the node whose class misses its σ¹ (the component spheres and screen sizes are made
//! of) by the most in absolute terms becomes a class of its own, until every node's σ¹ is
//! within [`COVER_LOG_ERROR`] of its class or the classes run out (farthest-point greedy,
//! which bounds the worst error, where k-means bounds the mean).
//!
//! Class centres are then snapped to the log grid of `cas_protocol::codebook::grid`, so the
//! books travel as small integers, and sorted largest first.

use cas_protocol::SpNode;
use cas_protocol::codebook::grid::snap;
use cas_protocol::codebook::{
    Codebooks, MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES,
};
use rayon::prelude::*;

use super::kdtree::KdTree;

const SAMPLES_PER_CLASS: usize = 64;
const LLOYD_ITERATIONS: usize = 8;
/// Lloyd stops early once no centre moves more than this (in ln σ, i.e. relative).
const CONVERGED_SHIFT: f32 = 1e-5;
const ASSIGN_CHUNK: usize = 4096;
/// One class in this many is held back for the farthest-point coverage pass.
const COVER_SHARE: usize = 4;
/// Coverage stops once every node's log-space distance to its class is below this (ln 1.1:
/// a 10 % error on one σ component).
pub const COVER_LOG_ERROR: f32 = 0.0953;

/// Codebooks of at most `sizes` (clamped to 1..=4096, 4096, 64) entries, each entry sorted
/// descending. Fewer distinct σ values than classes give a smaller, exact codebook; without
/// colour on any node `sigma_c` is empty.
pub fn build_codebooks(nodes: &[SpNode], sizes: [usize; 3]) -> Codebooks {
    build_codebooks_from(
        nodes.iter().map(|n| n.sigma_p.to_array()).collect(),
        nodes.iter().map(|n| n.sigma_n.to_array()).collect(),
        nodes
            .iter()
            .filter_map(|n| n.color.map(|c| c.sigma_c.to_array()))
            .collect(),
        sizes,
    )
}

/// [`build_codebooks`] from the nodes' σ values alone (in the nodes' order: a build that
/// does not hold its nodes).
pub fn build_codebooks_from(
    sigma_p: Vec<[f32; 3]>,
    sigma_n: Vec<[f32; 2]>,
    colors: Vec<[f32; 3]>,
    sizes: [usize; 3],
) -> Codebooks {
    let max = [
        MAX_SIGMA_P_CLASSES,
        MAX_SIGMA_N_CLASSES,
        MAX_SIGMA_C_CLASSES,
    ];
    let [kp, kn, kc] = [0, 1, 2].map(|i| sizes[i].clamp(1, max[i]));
    let sigma_p = classes(sigma_p, kp);
    let sigma_n = classes(sigma_n, kn);
    let sigma_c = if colors.is_empty() {
        Vec::new()
    } else {
        classes(colors, kc)
    };
    Codebooks {
        sigma_p,
        sigma_n,
        sigma_c,
    }
}

fn classes<const D: usize>(sigmas: Vec<[f32; D]>, k: usize) -> Vec<[f32; D]> {
    let logs: Vec<[f32; D]> = sigmas
        .into_iter()
        .filter(|s| s.iter().all(|x| x.is_finite() && *x > 0.0))
        .map(|s| s.map(f32::ln))
        .collect();
    let mut distinct = logs.clone();
    distinct.par_sort_unstable_by(lexicographic);
    distinct.dedup();
    let centres = if distinct.len() <= k {
        distinct
    } else {
        let k_means = k - k / COVER_SHARE;
        let stride = logs.len().div_ceil(SAMPLES_PER_CLASS * k_means).max(1);
        let sample: Vec<[f32; D]> = logs.iter().step_by(stride).copied().collect();
        drop(logs);
        let mut centres = lloyd(&sample, seed_morton(&sample, k_means));
        let spare = k.saturating_sub(centres.len());
        cover(&distinct, &mut centres, spare);
        centres
    };
    let mut books: Vec<[f32; D]> = centres
        .into_iter()
        .map(|c| {
            let mut s = c.map(|l| snap(l.exp()));
            s.sort_unstable_by(|a, b| b.total_cmp(a));
            s
        })
        .collect();
    books.sort_unstable_by(|a, b| lexicographic(b, a));
    books.dedup();
    books
}

/// Coverage of the largest σ¹ first: adds up to `spare` centres, each the value whose class
/// (nearest by the classifier's log distance) misses its σ¹ by the most in absolute terms —
/// what a sphere or a screen size gets wrong, so the top of the tree comes first — until every
/// value's σ¹ is within [`COVER_LOG_ERROR`] of its class's or the classes run out.
fn cover<const D: usize>(values: &[[f32; D]], centres: &mut Vec<[f32; D]>, spare: usize) {
    if spare == 0 || centres.is_empty() {
        return;
    }
    let tree = KdTree::new(centres);
    // Absolute σ¹ error of a value against a class's log σ¹.
    let miss = |v: &[f32; D], class_log1: f32| (v[0].exp() - class_log1.exp()).abs();
    // (value, squared log distance to its class, that class's log σ¹); only values outside the
    // tolerance can ever be chosen.
    let mut far: Vec<([f32; D], f32, f32)> = values
        .par_iter()
        .filter_map(|v| {
            let (id, d2) = tree.nearest(v)?;
            let c1 = centres[id as usize][0];
            ((v[0] - c1).abs() > COVER_LOG_ERROR).then_some((*v, d2, c1))
        })
        .collect();
    for _ in 0..spare {
        let Some(&(pick, _, _)) = far
            .iter()
            .max_by(|a, b| miss(&a.0, a.2).total_cmp(&miss(&b.0, b.2)))
        else {
            return;
        };
        centres.push(pick);
        far.retain_mut(|(v, d2, c1)| {
            let to_pick = distance2(v, &pick);
            if to_pick < *d2 {
                *d2 = to_pick;
                *c1 = pick[0];
            }
            (v[0] - *c1).abs() > COVER_LOG_ERROR
        });
    }
}

fn lexicographic<const D: usize>(a: &[f32; D], b: &[f32; D]) -> std::cmp::Ordering {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.total_cmp(y))
        .find(|o| o.is_ne())
        .unwrap_or(std::cmp::Ordering::Equal)
}

fn distance2<const D: usize>(a: &[f32; D], b: &[f32; D]) -> f32 {
    (0..D).map(|i| (a[i] - b[i]) * (a[i] - b[i])).sum()
}

/// Deterministic seeding: the samples in Morton (Z-curve) order, duplicates removed, and `k`
/// of them taken at even steps along that order. The curve keeps nearby values together, so
/// the seeds are spread over the occupied region and (most samples being distinct) follow its
/// density; Lloyd passes refine them. O(n log n), unlike k-means++'s O(n·k).
fn seed_morton<const D: usize>(sample: &[[f32; D]], k: usize) -> Vec<[f32; D]> {
    let mut lo = [f32::INFINITY; D];
    let mut hi = [f32::NEG_INFINITY; D];
    for s in sample {
        for d in 0..D {
            lo[d] = lo[d].min(s[d]);
            hi[d] = hi[d].max(s[d]);
        }
    }
    let bits = 63 / D as u32;
    let cells = ((1u64 << bits) - 1) as f32;
    let key = |s: &[f32; D]| {
        let mut code = 0u64;
        let q: [u64; D] = std::array::from_fn(|d| {
            let span = (hi[d] - lo[d]).max(f32::MIN_POSITIVE);
            (((s[d] - lo[d]) / span).clamp(0.0, 1.0) * cells) as u64
        });
        for bit in (0..bits).rev() {
            for value in q {
                code = (code << 1) | ((value >> bit) & 1);
            }
        }
        code
    };
    let mut keyed: Vec<(u64, [f32; D])> = sample.par_iter().map(|s| (key(s), *s)).collect();
    keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then_with(|| lexicographic(&a.1, &b.1)));
    keyed.dedup_by(|a, b| a.1 == b.1);
    let n = keyed.len();
    let take = k.min(n);
    (0..take)
        .map(|i| keyed[(2 * i + 1) * n / (2 * take)].1)
        .collect()
}

/// Lloyd iterations; centres no sample chose in the last assignment are dropped.
fn lloyd<const D: usize>(sample: &[[f32; D]], mut centres: Vec<[f32; D]>) -> Vec<[f32; D]> {
    let mut counts = vec![0u64; centres.len()];
    for _ in 0..LLOYD_ITERATIONS {
        let tree = KdTree::new(&centres);
        let k = centres.len();
        // The nearest-centre search runs in parallel; the sums run in sample order, so the
        // classes (and the archive) are the same bits on every run.
        let nearest: Vec<Option<u32>> = sample
            .par_chunks(ASSIGN_CHUNK)
            .flat_map_iter(|chunk| chunk.iter().map(|s| tree.nearest(s).map(|(id, _)| id)))
            .collect();
        let mut sums = vec![[0f64; D]; k];
        let mut new_counts = vec![0u64; k];
        for (s, id) in sample.iter().zip(&nearest) {
            if let Some(id) = id {
                let id = *id as usize;
                new_counts[id] += 1;
                for d in 0..D {
                    sums[id][d] += f64::from(s[d]);
                }
            }
        }
        let mut max_shift = 0f32;
        for (i, centre) in centres.iter_mut().enumerate() {
            if new_counts[i] > 0 {
                let moved = sums[i].map(|s| (s / new_counts[i] as f64) as f32);
                max_shift = max_shift.max(distance2(&moved, centre).sqrt());
                *centre = moved;
            }
        }
        counts = new_counts;
        if max_shift <= CONVERGED_SHIFT {
            break;
        }
    }
    centres
        .into_iter()
        .zip(counts)
        .filter(|&(_, c)| c > 0)
        .map(|(centre, _)| centre)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use cas_protocol::codebook::grid::grid_code;

    #[test]
    fn few_distinct_values_give_a_class_each_up_to_the_grid() {
        let values = vec![[3.0, 2.0, 1.0], [3.0, 2.0, 1.0], [0.5, 0.25, 0.125]];
        let c = classes(values, 16);
        assert_eq!(c.len(), 2);
        // Largest first, each within the grid's rounding and on the grid.
        assert!((c[0][0] / 3.0 - 1.0).abs() < 0.003 && (c[0][2] - 1.0).abs() < 1e-6);
        assert!((c[1][1] - 0.25).abs() < 1e-6);
        assert!(c.iter().flatten().all(|&v| grid_code(v).is_some()));
    }

    #[test]
    fn rare_large_values_get_classes_of_their_own() {
        // A tree's shape: many small σ, a few large ones at the top (one per level).
        let mut values: Vec<[f32; 3]> = (0..20_000)
            .map(|i| {
                let s = 1e-3 * (1.0 + (i % 97) as f32 / 97.0);
                [s, 0.7 * s, 0.1 * s]
            })
            .collect();
        let tops: Vec<f32> = (0..8).map(|level| 0.5 / 1.6f32.powi(level)).collect();
        values.extend(tops.iter().map(|&s| [s, 0.8 * s, 0.5 * s]));
        let c = classes(values, 64);
        for top in tops {
            let query = [top, 0.8 * top, 0.5 * top].map(f32::ln);
            let nearest = c
                .iter()
                .min_by(|a, b| {
                    let d = |e: &[f32; 3]| distance2(&e.map(f32::ln), &query);
                    d(a).total_cmp(&d(b))
                })
                .expect("classes");
            assert!(
                (nearest[0] / top).ln().abs() <= COVER_LOG_ERROR,
                "σ¹ {top} decodes to {}",
                nearest[0]
            );
        }
    }

    #[test]
    fn many_values_fill_k_classes_sorted() {
        let values: Vec<[f32; 2]> = (1..5000).map(|i| [i as f32, 1.0 / i as f32]).collect();
        let c = classes(values, 64);
        assert!(c.len() <= 64 && c.len() > 32, "{}", c.len());
        assert!(c.iter().all(|v| v[0] >= v[1]));
    }
}
