//! Sparse leaves split down to their points (beyond the thesis' leaf size): a leaf whose
//! points lie much further apart than the median leaf's is one wide Gaussian over empty space
//! (stray scan points: foliage, spray), which a client draws as a block.

use cas_protocol::node_id::MAX_DEPTH;

use super::BuildError;
use super::build::{PreorderNode, SplitContext};
use super::split::{PointRec, split_points};

/// A leaf whose points are this many times further apart than the median leaf's is split
/// on, down to single points: a few scan points strewn over empty space (foliage, spray,
/// stray returns) would otherwise be one wide Gaussian, drawn as a block across the gap.
/// 4 means a sampling density 16 times below the median; on the meshes of the test data a
/// dozen leaves at most reach it.
const SPARSE_SPACING_FACTOR: f64 = 4.0;

/// Leaves with fewer points than this do not vote on the median spacing (their spread says
/// little about the sampling).
const SPACING_VOTE_MIN_POINTS: usize = 4;

/// A node's point spacing, up to a constant: the RMS distance of its points from their mean
/// over √n. For n points spread evenly over a patch of surface at spacing h this is about
/// h / √(2π), whatever n is, so leaves of different sizes compare directly.
fn spacing_measure(recs: &[PointRec]) -> f64 {
    let n = recs.len() as f64;
    if recs.len() < 2 {
        return 0.0;
    }
    let mut mean = [0f64; 3];
    for r in recs {
        for (m, &c) in mean.iter_mut().zip(&r.pos) {
            *m += f64::from(c);
        }
    }
    let mean = mean.map(|m| m / n);
    let spread2 = recs
        .iter()
        .map(|r| {
            (0..3)
                .map(|k| (f64::from(r.pos[k]) - mean[k]).powi(2))
                .sum::<f64>()
        })
        .sum::<f64>()
        / n;
    spread2.sqrt() / n.sqrt()
}

/// The tree of `preorder` with every sparse leaf (see [`SPARSE_SPACING_FACTOR`]) split on
/// until its parts are no sparser than the limit or hold one point. Approximate by design:
/// "sparse" is against the median leaf of this model, not a local density estimate.
pub(super) fn split_sparse_leaves(
    recs: &mut [PointRec],
    preorder: Vec<PreorderNode>,
    ctx: &SplitContext,
) -> Result<Vec<PreorderNode>, BuildError> {
    let votes = leaf_votes(&preorder, recs);
    match sparse_limit(votes) {
        Some(limit) => regrow_sparse(recs, &preorder, 0, limit, ctx),
        None => Ok(preorder),
    }
}

/// The spacing of every leaf that votes on the median (in preorder). A tree built as
/// separate subtrees gathers the votes of all of them before any is regrown.
pub(super) fn leaf_votes(preorder: &[PreorderNode], recs: &[PointRec]) -> Vec<f64> {
    preorder
        .iter()
        .filter(|p| p.right == 0 && p.count as usize >= SPACING_VOTE_MIN_POINTS)
        .map(|p| spacing_measure(&recs[p.start as usize..(p.start + p.count) as usize]))
        .collect()
}

/// The spacing above which a leaf is sparse: [`SPARSE_SPACING_FACTOR`] times the median
/// vote; `None` when nothing voted or the median is zero.
pub(super) fn sparse_limit(mut votes: Vec<f64>) -> Option<f64> {
    if votes.is_empty() {
        return None;
    }
    let mid = votes.len() / 2;
    let (_, &mut median, _) = votes.select_nth_unstable_by(mid, f64::total_cmp);
    let limit = SPARSE_SPACING_FACTOR * median;
    (limit.is_finite() && limit > 0.0).then_some(limit)
}

/// `preorder` (a subtree whose root is at `depth`, its records' starts relative to `recs`)
/// with every leaf sparser than `limit` grown in place.
pub(super) fn regrow_sparse(
    recs: &mut [PointRec],
    preorder: &[PreorderNode],
    depth: u32,
    limit: f64,
    ctx: &SplitContext,
) -> Result<Vec<PreorderNode>, BuildError> {
    let sparse = |recs: &[PointRec]| recs.len() >= 2 && spacing_measure(recs) > limit;
    let mut out: Vec<PreorderNode> = Vec::with_capacity(preorder.len() + preorder.len() / 64);
    regrow(preorder, 0, depth, recs, ctx, &sparse, &mut out)?;
    Ok(out)
}

/// Copies the subtree of `preorder[old]` to `out`, growing each sparse leaf in place.
fn regrow(
    preorder: &[PreorderNode],
    old: usize,
    depth: u32,
    recs: &mut [PointRec],
    ctx: &SplitContext,
    sparse: &dyn Fn(&[PointRec]) -> bool,
    out: &mut Vec<PreorderNode>,
) -> Result<(), BuildError> {
    let node = preorder[old];
    if node.right == 0 {
        let range = node.start as usize..(node.start + node.count) as usize;
        return split_sparse(&mut recs[range], node.start, depth, ctx, sparse, out);
    }
    let me = out.len();
    out.push(PreorderNode { right: 0, ..node });
    regrow(preorder, old + 1, depth + 1, recs, ctx, sparse, out)?;
    out[me].right = (out.len() - me) as u32;
    regrow(
        preorder,
        old + node.right as usize,
        depth + 1,
        recs,
        ctx,
        sparse,
        out,
    )
}

/// Emits the subtree of a leaf's points: split (2-means) while `sparse` says so.
fn split_sparse(
    recs: &mut [PointRec],
    start: u32,
    depth: u32,
    ctx: &SplitContext,
    sparse: &dyn Fn(&[PointRec]) -> bool,
    out: &mut Vec<PreorderNode>,
) -> Result<(), BuildError> {
    if depth > MAX_DEPTH {
        return Err(BuildError::TooDeep { depth });
    }
    let me = out.len();
    out.push(PreorderNode {
        start,
        count: recs.len() as u32,
        right: 0,
    });
    if !sparse(recs) {
        return Ok(());
    }
    let Some((k, _)) = split_points(recs, ctx.sigma_floor) else {
        return Ok(());
    };
    let (left, right) = recs.split_at_mut(k);
    split_sparse(left, start, depth + 1, ctx, sparse, out)?;
    out[me].right = (out.len() - me) as u32;
    split_sparse(right, start + k as u32, depth + 1, ctx, sparse, out)
}
