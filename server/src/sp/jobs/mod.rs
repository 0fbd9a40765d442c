//! A statistical point build as independent jobs. The top-down 2-means split (§3.2.1) makes
//! every subtree below a cut of the tree depend on its own points alone, so:
//!
//! 1. [`plan`] splits the top of the tree, stopping at nodes of at most `subtree_points`
//!    points, and writes the points of each such top leaf to a partition file;
//! 2. [`split_subtree`] splits one partition (any process or machine may run each, in any
//!    order, and a failed one may be rerun alone);
//! 3. [`assemble`] gathers every subtree's votes on the sparse-leaf rule, grows the sparse
//!    leaves, computes every node's Gaussians one subtree in memory at a time (the top
//!    nodes' by streaming their subtrees' points in order, twice) and returns the tree.
//!
//! The result is the tree [`super::build_tree`] makes of the same input, bit for bit: every
//! split sees the same points in the same order, and every node's statistics are summed in
//! the same order. The plan step still holds the whole input in memory; the subtree and
//! assembly steps hold one partition and the node records.

mod files;

use cas_protocol::SpNode;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use files::{FileKind, read_value, write_value};
pub use files::{WORK_FORMAT_VERSION, WorkDir};

use super::build::{
    PreorderNode, Reporter, SplitContext, build_subtree, check_input, point_recs, preorder_stats,
    sigma_p_floor, tree_from_preorder,
};
use super::node_stats::{FirstPass, NormalPass, StatsContext, unit_normal};
use super::octree::Cell;
use super::sparse::{leaf_votes, regrow_sparse, sparse_limit};
use super::split::PointRec;
use super::{BuildError, BuildParams, BuildPhase, BuildProgress, Hierarchy, PcaMode, SpTree};
use crate::import::PointCloud;

/// Why a job build step failed.
#[derive(Debug, Error)]
pub enum JobError {
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {why}")]
    Corrupt {
        path: std::path::PathBuf,
        why: String,
    },
    #[error("{0}: no plan here (run the plan step first)")]
    NoPlan(std::path::PathBuf),
    #[error("subtree {subtree} is not in the plan (it has subtrees 0..{count})")]
    NoSuchSubtree { subtree: usize, count: usize },
    #[error("subtree jobs not finished yet: {}", list(.0))]
    Unfinished(Vec<usize>),
    #[error("{0}")]
    Unsupported(&'static str),
    #[error("--subtree-points {0} is below the smallest useful subtree ({min})", min = MIN_SUBTREE_POINTS)]
    SubtreePoints(usize),
}

fn list(items: &[usize]) -> String {
    let shown: Vec<String> = items.iter().take(16).map(usize::to_string).collect();
    if items.len() > 16 {
        format!("{} … ({} in all)", shown.join(", "), items.len())
    } else {
        shown.join(", ")
    }
}

/// Subtrees smaller than this would make more files than work.
pub const MIN_SUBTREE_POINTS: usize = 1024;

/// What the plan step decided, and everything the later steps need of the input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub leaf_size: u32,
    pub beta: bool,
    /// Colour Gaussians are built (the input has colour and it was asked for).
    pub has_color: bool,
    pub has_normals: bool,
    pub sigma_p_floor: f64,
    pub input_points: u64,
    pub offset: [f64; 3],
    /// Box of every input point (model-local).
    pub points_bbox: [[f32; 3]; 2],
    /// The top of the tree in preorder (`start`, `count`, `right` as in the builder); its
    /// leaves are the subtrees, in order.
    pub top: Vec<[u32; 3]>,
    pub subtrees: Vec<SubtreeSpec>,
    /// Settings of the caller's that the assembly step needs (the CLI's archive options, as
    /// JSON text).
    pub settings: String,
}

/// One subtree job: a leaf of the plan's top.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SubtreeSpec {
    /// Its node in `Plan::top`.
    pub top_node: u32,
    /// Its first point in the final point order, and its point count.
    pub start: u32,
    pub count: u32,
    pub depth: u32,
}

/// One input point in a partition file.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct PartPoint {
    pos: [f32; 3],
    /// Zero where the input has none (a zero normal reads as missing, as in the builder).
    normal: [f32; 3],
    color: [u8; 3],
    /// Index in the input.
    index: u32,
}

/// What a subtree job found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct SubtreeSplit {
    /// The subtree in preorder, point ranges relative to the subtree.
    preorder: Vec<[u32; 3]>,
    /// The partition's points in split order.
    order: Vec<u32>,
    /// Spacing votes of its leaves on the sparse-leaf rule.
    votes: Vec<f64>,
}

fn to_preorder(n: &[u32; 3]) -> PreorderNode {
    PreorderNode {
        start: n[0],
        count: n[1],
        right: n[2],
    }
}

fn from_preorder(p: &PreorderNode) -> [u32; 3] {
    [p.start, p.count, p.right]
}

fn params_of(plan: &Plan) -> BuildParams {
    BuildParams {
        leaf_size: plan.leaf_size as usize,
        beta: plan.beta,
        ..BuildParams::default()
    }
}

/// Step 1: splits the top of `cloud`'s tree down to nodes of at most `subtree_points`
/// points, writes their partitions and then the plan into `dir`, and returns the plan.
pub fn plan(
    cloud: &PointCloud,
    params: &BuildParams,
    subtree_points: usize,
    settings: String,
    dir: &WorkDir,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<Plan, JobError> {
    params.validate()?;
    if params.hierarchy != Hierarchy::TwoMeans {
        return Err(JobError::Unsupported(
            "subtree jobs build the 2-means hierarchy only (--hierarchy octree builds in one piece)",
        ));
    }
    if params.pca != PcaMode::Separate {
        return Err(JobError::Unsupported(
            "subtree jobs build separate Gaussians only (--pca needs the whole input at once)",
        ));
    }
    if subtree_points < MIN_SUBTREE_POINTS {
        return Err(JobError::SubtreePoints(subtree_points));
    }
    check_input(cloud)?;
    // Results of an earlier plan must not be taken for this one's.
    dir.clear()?;
    std::fs::create_dir_all(dir.root()).map_err(|source| JobError::Io {
        path: dir.root().to_path_buf(),
        source,
    })?;
    let n = cloud.positions.len();
    let mut recs = point_recs(&cloud.positions);
    let sigma_floor = sigma_p_floor(&cloud.positions);
    let ctx = SplitContext::new(
        sigma_floor,
        params,
        Reporter::new(BuildPhase::Split, n as u64, progress),
        subtree_points,
    );
    let mut top = Vec::new();
    build_subtree(
        &mut recs,
        0,
        0,
        Cell::bounding_cube(&cloud.positions),
        &ctx,
        &mut top,
    )?;
    let subtrees = leaves_of(&top);
    let colors = cloud.colors.as_deref().filter(|_| params.color);
    subtrees.par_iter().enumerate().try_for_each(|(k, spec)| {
        let range = spec.start as usize..(spec.start + spec.count) as usize;
        let points: Vec<PartPoint> = recs[range]
            .iter()
            .map(|r| {
                let i = r.index as usize;
                PartPoint {
                    pos: r.pos,
                    normal: cloud.normals.get(i).copied().unwrap_or([0.0; 3]),
                    color: colors.and_then(|c| c.get(i)).copied().unwrap_or([0; 3]),
                    index: r.index,
                }
            })
            .collect();
        write_value(&dir.partition_path(k), FileKind::Partition, &points)
    })?;
    let plan = Plan {
        leaf_size: params.leaf_size as u32,
        beta: params.beta,
        has_color: colors.is_some(),
        has_normals: !cloud.normals.is_empty(),
        sigma_p_floor: sigma_floor,
        input_points: n as u64,
        offset: cloud.offset,
        points_bbox: super::points_bbox(&cloud.positions),
        top: top.iter().map(from_preorder).collect(),
        subtrees,
        settings,
    };
    // Written last: a plan file means every partition is in place.
    write_value(&dir.plan_path(), FileKind::Plan, &plan)?;
    Ok(plan)
}

/// The leaves of a preorder tree, in order, with their depths.
fn leaves_of(top: &[PreorderNode]) -> Vec<SubtreeSpec> {
    let mut out = Vec::new();
    let mut stack = vec![(0usize, 0u32)];
    while let Some((i, depth)) = stack.pop() {
        let Some(node) = top.get(i) else { continue };
        if node.right == 0 {
            out.push(SubtreeSpec {
                top_node: i as u32,
                start: node.start,
                count: node.count,
                depth,
            });
        } else {
            // Right pushed first so the left subtree comes out first.
            stack.push((i + node.right as usize, depth + 1));
            stack.push((i + 1, depth + 1));
        }
    }
    out
}

/// The plan in `dir`.
pub fn read_plan(dir: &WorkDir) -> Result<Plan, JobError> {
    read_value(&dir.plan_path(), FileKind::Plan)?.ok_or_else(|| JobError::NoPlan(dir.root().into()))
}

fn read_partition(dir: &WorkDir, plan: &Plan, k: usize) -> Result<Vec<PartPoint>, JobError> {
    let path = dir.partition_path(k);
    let points: Vec<PartPoint> =
        read_value(&path, FileKind::Partition)?.ok_or_else(|| JobError::Corrupt {
            path: path.clone(),
            why: "partition missing (rerun the plan step)".into(),
        })?;
    let expected = plan.subtrees[k].count as usize;
    if points.len() != expected {
        return Err(JobError::Corrupt {
            path,
            why: format!("{} points where the plan has {expected}", points.len()),
        });
    }
    Ok(points)
}

fn spec(plan: &Plan, k: usize) -> Result<SubtreeSpec, JobError> {
    plan.subtrees
        .get(k)
        .copied()
        .ok_or(JobError::NoSuchSubtree {
            subtree: k,
            count: plan.subtrees.len(),
        })
}

/// Whether subtree `k`'s job has finished (its result is in place and reads back).
pub fn is_split(dir: &WorkDir, k: usize) -> bool {
    matches!(
        read_value::<SubtreeSplit>(&dir.split_path(k), FileKind::Split),
        Ok(Some(_))
    )
}

/// Step 2: splits subtree `k` of the plan in `dir` and writes its result there.
pub fn split_subtree(
    dir: &WorkDir,
    plan: &Plan,
    k: usize,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<(), JobError> {
    let spec = spec(plan, k)?;
    let points = read_partition(dir, plan, k)?;
    let mut recs = local_recs(
        &points,
        (0..points.len() as u32).collect::<Vec<_>>().as_slice(),
    );
    let params = params_of(plan);
    let ctx = SplitContext::new(
        plan.sigma_p_floor,
        &params,
        Reporter::new(BuildPhase::Split, points.len() as u64, progress),
        0,
    );
    let mut preorder = Vec::new();
    let positions: Vec<[f32; 3]> = points.iter().map(|p| p.pos).collect();
    build_subtree(
        &mut recs,
        0,
        spec.depth,
        Cell::bounding_cube(&positions),
        &ctx,
        &mut preorder,
    )?;
    let split = SubtreeSplit {
        votes: leaf_votes(&preorder, &recs),
        order: recs.iter().map(|r| r.index).collect(),
        preorder: preorder.iter().map(from_preorder).collect(),
    };
    write_value(&dir.split_path(k), FileKind::Split, &split)
}

/// Records of a partition's points in `order`, indexed by position in the partition.
fn local_recs(points: &[PartPoint], order: &[u32]) -> Vec<PointRec> {
    order
        .iter()
        .map(|&i| PointRec {
            pos: points[i as usize].pos,
            index: i,
        })
        .collect()
}

/// One subtree, finished: its nodes and its points in final order.
struct Finished {
    preorder: Vec<PreorderNode>,
    nodes: Vec<SpNode>,
    order: Vec<u32>,
}

/// Step 3: the whole tree from the plan and every subtree's result in `dir`.
pub fn assemble(
    dir: &WorkDir,
    plan: &Plan,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<SpTree, JobError> {
    let unfinished: Vec<usize> = (0..plan.subtrees.len())
        .filter(|&k| !dir.split_path(k).exists())
        .collect();
    if !unfinished.is_empty() {
        return Err(JobError::Unfinished(unfinished));
    }
    let mut splits = Vec::with_capacity(plan.subtrees.len());
    let mut votes = Vec::new();
    for k in 0..plan.subtrees.len() {
        let path = dir.split_path(k);
        let split: SubtreeSplit =
            read_value(&path, FileKind::Split)?.ok_or(JobError::Unfinished(vec![k]))?;
        if split.order.len() != plan.subtrees[k].count as usize {
            return Err(JobError::Corrupt {
                path,
                why: "its point count differs from the plan's".into(),
            });
        }
        votes.extend_from_slice(&split.votes);
        splits.push((split.preorder, split.order));
    }
    let limit = sparse_limit(votes);

    let top: Vec<PreorderNode> = plan.top.iter().map(to_preorder).collect();
    let ancestors = ancestors_of(&top, &plan.subtrees);
    let params = params_of(plan);
    let total_nodes: u64 = splits.iter().map(|(p, _)| p.len() as u64).sum();
    let reporter = Reporter::new(BuildPhase::Statistics, total_nodes, progress);
    let mut first: Vec<FirstPass> = vec![FirstPass::default(); top.len()];
    let mut finished = Vec::with_capacity(splits.len());
    for (k, (preorder, order)) in splits.into_iter().enumerate() {
        let spec = plan.subtrees[k];
        let points = read_partition(dir, plan, k)?;
        check_order(dir, &order, points.len(), k)?;
        let mut recs = local_recs(&points, &order);
        let mut preorder: Vec<PreorderNode> = preorder.iter().map(to_preorder).collect();
        check_preorder(dir, &preorder, points.len(), k)?;
        if let Some(limit) = limit {
            let ctx = SplitContext::new(
                plan.sigma_p_floor,
                &params,
                Reporter::new(BuildPhase::Split, 0, &|_| {}),
                0,
            );
            preorder = regrow_sparse(&mut recs, &preorder, spec.depth, limit, &ctx)?;
        }
        let normals: Vec<[f32; 3]> = if plan.has_normals {
            points.iter().map(|p| p.normal).collect()
        } else {
            Vec::new()
        };
        let colors: Option<Vec<[u8; 3]>> = plan
            .has_color
            .then(|| points.iter().map(|p| p.color).collect());
        let stats = StatsContext {
            normals: &normals,
            colors: colors.as_deref(),
            sigma_p_floor: plan.sigma_p_floor,
            beta: plan.beta,
        };
        let nodes = preorder_stats(&preorder, &recs, &stats, &reporter);
        for r in &recs {
            let p = &points[r.index as usize];
            let normal = unit_normal(&normals, r.index);
            let color = plan.has_color.then_some(p.color);
            for &a in &ancestors[k] {
                first[a as usize].add(p.pos, normal, color);
            }
        }
        finished.push(Finished {
            preorder,
            nodes,
            order: recs.iter().map(|r| r.index).collect(),
        });
    }

    // The second sweep of the top nodes: normals about each one's mean normal.
    let mut normal_passes: Vec<NormalPass> = first.iter().map(FirstPass::normal_pass).collect();
    if plan.has_normals {
        for (k, done) in finished.iter().enumerate() {
            let points = read_partition(dir, plan, k)?;
            let normals: Vec<[f32; 3]> = points.iter().map(|p| p.normal).collect();
            for &i in &done.order {
                if let Some(n) = unit_normal(&normals, i) {
                    for &a in &ancestors[k] {
                        normal_passes[a as usize].add(n);
                    }
                }
            }
        }
    }
    let top_nodes: Vec<Option<SpNode>> = top
        .iter()
        .zip(first.iter().zip(&normal_passes))
        .map(|(node, (f, np))| {
            (node.right != 0).then(|| f.finish(np, plan.has_color, plan.sigma_p_floor, plan.beta))
        })
        .collect();

    // Global point order: every subtree's points in final order, by input index.
    let mut point_order = Vec::with_capacity(plan.input_points as usize);
    for (k, done) in finished.iter().enumerate() {
        let points = read_partition(dir, plan, k)?;
        point_order.extend(done.order.iter().map(|&i| points[i as usize].index));
    }
    let (preorder, nodes) = splice(&top, &top_nodes, &plan.subtrees, finished);
    Ok(tree_from_preorder(&preorder, nodes, point_order))
}

/// For each subtree, its ancestors among the top's inner nodes (root first).
fn ancestors_of(top: &[PreorderNode], subtrees: &[SubtreeSpec]) -> Vec<Vec<u32>> {
    let mut path_to = vec![Vec::new(); top.len()];
    let mut stack = vec![(0usize, Vec::<u32>::new())];
    while let Some((i, path)) = stack.pop() {
        let Some(node) = top.get(i) else { continue };
        if node.right != 0 {
            let mut inner = path.clone();
            inner.push(i as u32);
            stack.push((i + node.right as usize, inner.clone()));
            stack.push((i + 1, inner));
        }
        path_to[i] = path;
    }
    subtrees
        .iter()
        .map(|s| {
            path_to
                .get(s.top_node as usize)
                .cloned()
                .unwrap_or_default()
        })
        .collect()
}

/// The whole tree in preorder: the top's inner nodes with each leaf replaced by its subtree
/// (point ranges moved to the subtree's place in the final order).
fn splice(
    top: &[PreorderNode],
    top_nodes: &[Option<SpNode>],
    subtrees: &[SubtreeSpec],
    finished: Vec<Finished>,
) -> (Vec<PreorderNode>, Vec<SpNode>) {
    let total: usize = top.len() + finished.iter().map(|f| f.nodes.len()).sum::<usize>();
    let mut out = Vec::with_capacity(total);
    let mut nodes = Vec::with_capacity(total);
    let mut by_top_node = std::collections::HashMap::new();
    for (spec, done) in subtrees.iter().zip(finished) {
        by_top_node.insert(spec.top_node as usize, (spec.start, done));
    }
    // Explicit stack of (top index, slot in `out` whose `right` to set after its left child).
    enum Step {
        Visit(usize),
        Right { parent: usize, next: usize },
    }
    let mut steps = vec![Step::Visit(0)];
    while let Some(step) = steps.pop() {
        match step {
            Step::Visit(i) => {
                let node = top[i];
                if node.right == 0 {
                    if let Some((start, done)) = by_top_node.remove(&i) {
                        out.extend(done.preorder.iter().map(|p| PreorderNode {
                            start: p.start + start,
                            ..*p
                        }));
                        nodes.extend(done.nodes);
                    }
                    continue;
                }
                let me = out.len();
                out.push(PreorderNode { right: 0, ..node });
                if let Some(Some(stats)) = top_nodes.get(i) {
                    nodes.push(*stats);
                }
                steps.push(Step::Right {
                    parent: me,
                    next: i + node.right as usize,
                });
                steps.push(Step::Visit(i + 1));
            }
            Step::Right { parent, next } => {
                out[parent].right = (out.len() - parent) as u32;
                steps.push(Step::Visit(next));
            }
        }
    }
    (out, nodes)
}

fn check_order(dir: &WorkDir, order: &[u32], n: usize, k: usize) -> Result<(), JobError> {
    let mut seen = vec![false; n];
    for &i in order {
        match seen.get_mut(i as usize) {
            Some(s) if !*s => *s = true,
            _ => {
                return Err(JobError::Corrupt {
                    path: dir.split_path(k),
                    why: "its point order is not a permutation of the partition".into(),
                });
            }
        }
    }
    Ok(())
}

/// A subtree result's node ranges stay inside its points and its links inside the subtree.
fn check_preorder(
    dir: &WorkDir,
    preorder: &[PreorderNode],
    n: usize,
    k: usize,
) -> Result<(), JobError> {
    let bad = preorder.is_empty()
        || preorder
            .first()
            .is_some_and(|r| r.start != 0 || r.count as usize != n)
        || preorder.iter().enumerate().any(|(i, p)| {
            (p.start as u64 + p.count as u64) > n as u64
                || p.count == 0
                || (p.right != 0 && (p.right < 2 || i + p.right as usize >= preorder.len()))
        });
    if bad {
        return Err(JobError::Corrupt {
            path: dir.split_path(k),
            why: "its node ranges do not fit its partition".into(),
        });
    }
    Ok(())
}
