//! Building the tree: a top-down parallel split of an index permutation (every node's points
//! stay one contiguous range, so no coordinates are copied per node), renumbering the
//! depth-first result breadth-first, then the per-node Gaussians of all nodes in parallel.

use std::sync::atomic::{AtomicU64, Ordering};

use cas_protocol::SpNode;
use cas_protocol::node_id::MAX_DEPTH;
use rayon::prelude::*;

use super::node_stats::{SIGMA_P_FLOOR_REL, StatsContext, node_stats};
use super::octree::{Cell, octree_split};
use super::split::{PointRec, SplitKind, split_points};
use super::{BuildError, BuildParams, BuildPhase, BuildProgress, Hierarchy, SpTree};
use crate::import::PointCloud;

/// Subtrees at least this large build their two halves on separate threads.
const PARALLEL_SUBTREE_MIN: usize = 4096;
/// Progress is reported about this many times per phase.
const PROGRESS_STEPS: u64 = 256;

/// Builds the statistical point hierarchy of `cloud` (§3.2.1). `progress` is called from any
/// thread, a few hundred times per phase.
pub fn build_tree(
    cloud: &PointCloud,
    params: &BuildParams,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<SpTree, BuildError> {
    params.validate()?;
    let n = cloud.positions.len();
    check_input(cloud)?;
    let mut recs = point_recs(&cloud.positions);
    let sigma_p_floor = sigma_p_floor(&cloud.positions);
    let ctx = SplitContext::new(
        sigma_p_floor,
        params,
        Reporter::new(BuildPhase::Split, n as u64, progress),
        0,
    );
    let mut preorder = Vec::new();
    let cell = Cell::bounding_cube(&cloud.positions);
    build_subtree(&mut recs, 0, 0, cell, &ctx, &mut preorder)?;
    if params.hierarchy == Hierarchy::TwoMeans {
        preorder = super::sparse::split_sparse_leaves(&mut recs, preorder, &ctx)?;
    }
    ctx.log_kinds(preorder.len());

    let stats = StatsContext {
        normals: &cloud.normals,
        colors: if params.color {
            cloud.colors.as_deref()
        } else {
            None
        },
        sigma_p_floor,
        beta: params.beta,
    };
    let reporter = Reporter::new(BuildPhase::Statistics, preorder.len() as u64, progress);
    let nodes = preorder_stats(&preorder, &recs, &stats, &reporter);
    let point_order = recs.par_iter().map(|r| r.index).collect();
    Ok(tree_from_preorder(&preorder, nodes, point_order))
}

/// One record per input point, indexed in input order.
pub(super) fn point_recs(positions: &[[f32; 3]]) -> Vec<PointRec> {
    positions
        .par_iter()
        .enumerate()
        .map(|(i, &pos)| PointRec {
            pos,
            index: i as u32,
        })
        .collect()
}

/// The Gaussians of every node of `preorder` (whose point ranges index `recs`), in preorder.
pub(super) fn preorder_stats(
    preorder: &[PreorderNode],
    recs: &[PointRec],
    stats: &StatsContext,
    reporter: &Reporter,
) -> Vec<SpNode> {
    // Depth-first order keeps a subtree's points in cache while its nodes are computed (and
    // rayon hands each thread contiguous index ranges, i.e. whole subtrees).
    preorder
        .par_iter()
        .with_min_len(64)
        .map(|p| {
            let start = p.start as usize;
            let node = node_stats(&recs[start..start + p.count as usize], stats);
            reporter.add(1);
            node
        })
        .collect()
}

/// The breadth-first tree of `preorder`, whose nodes are `nodes` (in preorder; moved to
/// breadth-first order in place) and whose point ranges index `point_order`.
pub(super) fn tree_from_preorder(
    preorder: &[PreorderNode],
    mut nodes: Vec<SpNode>,
    point_order: Vec<u32>,
) -> SpTree {
    let (topology, bfs_to_preorder) = breadth_first_topology(preorder);
    gather_in_place(&mut nodes, &bfs_to_preorder);
    SpTree {
        nodes,
        point_order,
        ..topology
    }
}

pub(super) fn check_input(cloud: &PointCloud) -> Result<(), BuildError> {
    let n = cloud.positions.len();
    if n == 0 {
        return Err(BuildError::Empty);
    }
    if u32::try_from(n).is_err() {
        return Err(BuildError::TooManyPoints(n));
    }
    // An empty normal array means "no normals": nodes then take f_p³ as their mean normal.
    if !cloud.normals.is_empty() && cloud.normals.len() != n {
        return Err(BuildError::LengthMismatch {
            what: "normals",
            found: cloud.normals.len(),
            expected: n,
        });
    }
    if let Some(colors) = &cloud.colors
        && colors.len() != n
    {
        return Err(BuildError::LengthMismatch {
            what: "colors",
            found: colors.len(),
            expected: n,
        });
    }
    if let Some(index) = cloud
        .positions
        .par_iter()
        .position_first(|p| !p.iter().all(|c| c.is_finite()))
    {
        return Err(BuildError::NonFinitePosition { index });
    }
    Ok(())
}

/// The absolute σ_p floor: [`SIGMA_P_FLOOR_REL`] of the bounding-box diagonal, or of the
/// coordinates' magnitude when all points coincide; never below what f32 can hold.
pub(super) fn sigma_p_floor(positions: &[[f32; 3]]) -> f64 {
    sigma_p_floor_by(positions, |p| *p)
}

/// [`sigma_p_floor`] of the positions `pos` gives for `items` (min and max are exact in any
/// order, so every caller gets the same bits).
pub(super) fn sigma_p_floor_by<T: Sync>(items: &[T], pos: impl Fn(&T) -> [f32; 3] + Sync) -> f64 {
    let (lo, hi) = items
        .par_iter()
        .map(&pos)
        .fold(
            || ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
            |(lo, hi), p| {
                (
                    [0, 1, 2].map(|k| lo[k].min(p[k])),
                    [0, 1, 2].map(|k| hi[k].max(p[k])),
                )
            },
        )
        .reduce(
            || ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
            |a, b| {
                (
                    [0, 1, 2].map(|k| a.0[k].min(b.0[k])),
                    [0, 1, 2].map(|k| a.1[k].max(b.1[k])),
                )
            },
        );
    let diagonal = (0..3)
        .map(|k| (f64::from(hi[k]) - f64::from(lo[k])).powi(2))
        .sum::<f64>()
        .sqrt();
    let scale = if diagonal > 0.0 {
        diagonal
    } else {
        items
            .iter()
            .flat_map(&pos)
            .fold(1.0f64, |m, c| m.max(f64::from(c).abs()))
    };
    (SIGMA_P_FLOOR_REL * scale).max(1e-30)
}

/// A node in depth-first order: its left child follows it, its right child is `right`
/// entries further on (0 for a leaf). Relative links let subtrees built on other threads be
/// concatenated without fixing up indices.
#[derive(Clone, Copy, Debug)]
pub(super) struct PreorderNode {
    pub(super) start: u32,
    pub(super) count: u32,
    pub(super) right: u32,
}

pub(super) struct SplitContext<'a> {
    pub(super) sigma_floor: f64,
    leaf_size: usize,
    progress: Reporter<'a>,
    /// Splits by rule: Mahalanobis, Euclidean, median (2-means hierarchy only).
    kinds: [AtomicU64; 3],
    hierarchy: Hierarchy,
    /// Nodes of at most this many points are left unsplit, to be built later as subtrees of
    /// their own (`jobs`); 0 splits everything.
    defer_at_most: usize,
}

impl<'a> SplitContext<'a> {
    pub(super) fn new(
        sigma_floor: f64,
        params: &BuildParams,
        progress: Reporter<'a>,
        defer_at_most: usize,
    ) -> Self {
        Self {
            sigma_floor,
            leaf_size: params.leaf_size,
            progress,
            kinds: Default::default(),
            hierarchy: params.hierarchy,
            defer_at_most,
        }
    }

    fn log_kinds(&self, nodes: usize) {
        let [maha, euclid, median] = self.kinds.each_ref().map(|k| k.load(Ordering::Relaxed));
        tracing::debug!(nodes, maha, euclid, median, "split finished");
    }
}

/// One split by the context's rule: the left side's length and both children's cells (the
/// 2-means tree passes its cell down unused).
fn split_node(
    recs: &mut [PointRec],
    cell: Cell,
    ctx: &SplitContext,
) -> Option<(usize, Cell, Cell)> {
    match ctx.hierarchy {
        Hierarchy::TwoMeans => {
            let (k, kind) = split_points(recs, ctx.sigma_floor)?;
            let slot = match kind {
                SplitKind::Mahalanobis => 0,
                SplitKind::Euclidean => 1,
                SplitKind::Median => 2,
            };
            ctx.kinds[slot].fetch_add(1, Ordering::Relaxed);
            Some((k, cell, cell))
        }
        Hierarchy::Octree => octree_split(recs, cell, ctx.sigma_floor as f32),
    }
}

pub(super) fn build_subtree(
    recs: &mut [PointRec],
    start: u32,
    depth: u32,
    cell: Cell,
    ctx: &SplitContext,
    out: &mut Vec<PreorderNode>,
) -> Result<(), BuildError> {
    if depth > MAX_DEPTH {
        return Err(BuildError::TooDeep { depth });
    }
    let n = recs.len();
    let me = out.len();
    out.push(PreorderNode {
        start,
        count: n as u32,
        right: 0,
    });
    let split = if n >= ctx.leaf_size && n > ctx.defer_at_most {
        split_node(recs, cell, ctx)
    } else {
        None
    };
    let Some((k, left_cell, right_cell)) = split else {
        ctx.progress.add(n as u64);
        return Ok(());
    };
    let (left, right) = recs.split_at_mut(k);
    let right_start = start + k as u32;
    if n >= PARALLEL_SUBTREE_MIN {
        let subtree = |recs: &mut [PointRec], start, cell| {
            let mut nodes = Vec::new();
            build_subtree(recs, start, depth + 1, cell, ctx, &mut nodes).map(|()| nodes)
        };
        let (l, r) = rayon::join(
            || subtree(left, start, left_cell),
            || subtree(right, right_start, right_cell),
        );
        let (l, r) = (l?, r?);
        out[me].right = 1 + l.len() as u32;
        out.extend_from_slice(&l);
        out.extend_from_slice(&r);
    } else {
        build_subtree(left, start, depth + 1, left_cell, ctx, out)?;
        out[me].right = (out.len() - me) as u32;
        build_subtree(right, right_start, depth + 1, right_cell, ctx, out)?;
    }
    Ok(())
}

/// Renumbers the depth-first nodes breadth-first: children are appended in pairs, so
/// siblings are adjacent and every parent precedes its children. Also returns, for each
/// breadth-first index, the depth-first one.
pub(super) fn breadth_first_topology(preorder: &[PreorderNode]) -> (SpTree, Vec<u32>) {
    let m = preorder.len();
    let mut order: Vec<u32> = Vec::with_capacity(m);
    let mut first_child = vec![0u32; m];
    let mut parent = vec![u32::MAX; m];
    order.push(0);
    let mut head = 0;
    while head < order.len() {
        let pre = order[head] as usize;
        let right = preorder[pre].right as usize;
        if right != 0 {
            let child = order.len();
            first_child[head] = child as u32;
            parent[child] = head as u32;
            parent[child + 1] = head as u32;
            order.push((pre + 1) as u32);
            order.push((pre + right) as u32);
        }
        head += 1;
    }
    let tree = SpTree {
        point_count: order.iter().map(|&p| preorder[p as usize].count).collect(),
        point_start: order.iter().map(|&p| preorder[p as usize].start).collect(),
        first_child,
        parent,
        ..SpTree::default()
    };
    (tree, order)
}

/// `items[i] = old items[from[i]]` for a permutation `from`, following its cycles so that no
/// second node array is ever allocated.
pub(super) fn gather_in_place<T: Copy>(items: &mut [T], from: &[u32]) {
    let mut done = vec![false; items.len()];
    for start in 0..items.len() {
        if done[start] {
            continue;
        }
        let first = items[start];
        let mut i = start;
        loop {
            done[i] = true;
            let j = from[i] as usize;
            if j == start {
                items[i] = first;
                break;
            }
            items[i] = items[j];
            i = j;
        }
    }
}

/// Counts work done from any thread and calls the progress callback when another
/// 1/`PROGRESS_STEPS` of the phase is complete.
pub(super) struct Reporter<'a> {
    phase: BuildPhase,
    total: u64,
    done: AtomicU64,
    callback: &'a (dyn Fn(BuildProgress) + Sync),
}

impl<'a> Reporter<'a> {
    pub(super) fn new(
        phase: BuildPhase,
        total: u64,
        callback: &'a (dyn Fn(BuildProgress) + Sync),
    ) -> Self {
        Self {
            phase,
            total,
            done: AtomicU64::new(0),
            callback,
        }
    }

    pub(super) fn add(&self, amount: u64) {
        let before = self.done.fetch_add(amount, Ordering::Relaxed);
        let after = before + amount;
        let step = |d: u64| d.saturating_mul(PROGRESS_STEPS) / self.total.max(1);
        if step(before) != step(after) || after == self.total {
            (self.callback)(BuildProgress {
                phase: self.phase,
                done: after,
                total: self.total,
            });
        }
    }
}
