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

mod assemble;
mod files;
mod plan;
pub mod records;
mod subtree;

pub use assemble::{Assembled, assemble, assemble_streamed};
pub use plan::plan;
pub(crate) use plan::{PlanInput, plan_streamed};
pub use subtree::{is_split, split_subtree};

use cas_protocol::SpNode;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use files::{FileKind, read_value, write_value};
pub use records::PointRecord;
use records::{RecordWriter, for_each_record};

const PARTITION_MAGIC: &[u8; 8] = b"CASPART\0";
pub use files::{WORK_FORMAT_VERSION, WorkDir, free_bytes};

use super::build::{
    PreorderNode, Reporter, SplitContext, build_subtree, check_input, gather_in_place, point_recs,
    preorder_stats, sigma_p_floor_by,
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
    #[error(
        "{path}: {free} bytes free, and a build of {points} points needs about {need} there for \
         its work files; free some or give --work-dir on a larger disk"
    )]
    NoSpace {
        path: std::path::PathBuf,
        free: u64,
        points: u64,
        need: u64,
    },
    #[error(
        "a memory limit of {limit} bytes is below what the plan step holds for {points} points \
         ({need} bytes, 20 a point); raise --memory-limit"
    )]
    MemoryLimit { limit: u64, points: u64, need: u64 },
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

/// The plan in `dir`.
pub fn read_plan(dir: &WorkDir) -> Result<Plan, JobError> {
    read_value(&dir.plan_path(), FileKind::Plan)?.ok_or_else(|| JobError::NoPlan(dir.root().into()))
}

/// Subtree `k`'s points, in the plan's split order.
fn read_partition(dir: &WorkDir, plan: &Plan, k: usize) -> Result<Vec<PointRecord>, JobError> {
    let path = dir.partition_path(k);
    if !path.exists() {
        return Err(JobError::Corrupt {
            path,
            why: "partition missing (rerun the plan step)".into(),
        });
    }
    let expected = plan.subtrees[k].count as usize;
    let mut points = Vec::with_capacity(expected);
    for_each_record(&path, PARTITION_MAGIC, &mut |r| {
        points.push(r);
        Ok(())
    })?;
    if points.len() != expected {
        return Err(JobError::Corrupt {
            path,
            why: format!("{} points where the plan has {expected}", points.len()),
        });
    }
    points.sort_unstable_by_key(|r| r.slot);
    if let Some((i, r)) = points
        .iter()
        .enumerate()
        .find(|(i, r)| r.slot as usize != *i)
    {
        return Err(JobError::Corrupt {
            path,
            why: format!(
                "point slot {} is out of range or taken twice (at {i})",
                r.slot
            ),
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

/// Records of a partition's points in `order`, indexed by position in the partition.
fn local_recs(points: &[PointRecord], order: &[u32]) -> Vec<PointRec> {
    order
        .iter()
        .map(|&i| PointRec {
            pos: points[i as usize].pos,
            index: i,
        })
        .collect()
}
