//! The statistical point builder (thesis §3.2.1, §3.2.2, §4.2.1): a binary tree of PCA nodes
//! built top-down by 2-means splits, the per-node Gaussians of position, normal and colour,
//! and the σ codebooks the 13/17-byte codes index. The tree is stored breadth-first so that a
//! node's children are adjacent and every lookup the streaming server does is O(1).

mod build;
mod codebook;
mod eigen;
pub mod jobs;
mod kdtree;
mod kmeans2;
mod moments;
mod node_stats;
mod octree;
mod quant;
mod sparse;
mod split;
pub mod unified;

use cas_protocol::SpNode;
use cas_protocol::codebook::{MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES};
use cas_protocol::node_id::MAX_DEPTH;
use thiserror::Error;

pub use build::build_tree;
pub use codebook::{build_codebooks, build_codebooks_from};
pub use node_stats::{ETA0, ETA1, SIGMA_C_FLOOR, SIGMA_N_FLOOR_RAD, SIGMA_P_FLOOR_REL, beta};
pub use quant::{points_bbox, quant_params, quant_params_for, quant_params_from};
pub(crate) use split::PointRec;

/// Smallest and largest accepted `leaf_size` (thesis §3.2.1: "between 6 and 30").
pub const LEAF_SIZE_RANGE: std::ops::RangeInclusive<usize> = 6..=30;

/// Builder settings (CLI `build`).
#[derive(Clone, Debug)]
pub struct BuildParams {
    /// Stop splitting at nodes with fewer points than this (6..=30, default 16).
    pub leaf_size: usize,
    /// Largest codebook sizes for σ_p, σ_n, σ_c (≤ 4096, 4096, 64); a small tree gets fewer
    /// classes ([`BuildParams::codebook_sizes_for`]).
    pub codebook_sizes: [usize; 3],
    /// Build colour Gaussians when the input has colour.
    pub color: bool,
    /// Apply the β curvature shrink of §2.3 to σ_p (off only to measure what it buys).
    pub beta: bool,
    /// How nodes are split: the thesis' 2-means, or the octree of Table 6.3's comparison.
    pub hierarchy: Hierarchy,
    /// Which nodes also store the correlations of their normals and colours with position
    /// (the unified Gaussian of §2.3.1, `unified`).
    pub pca: PcaMode,
}

/// Which nodes are unified (`cas-server build --pca`). A leaf is always separate, and so is
/// any node whose strongest correlation is below [`unified::MIN_STORED_CORRELATION`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PcaMode {
    /// Three independent Gaussians per node (§2.3).
    #[default]
    Separate,
    /// Every inner node.
    Unified,
    /// Inner nodes shallower than this depth (the thesis' hybrid, §6.3).
    Hybrid { below_depth: u32 },
}

/// The rule that splits a node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Hierarchy {
    /// 2-means with the Mahalanobis metric and its fallbacks (§3.2.1).
    #[default]
    TwoMeans,
    /// Cell midpoints, cycling x, y, z: an octree in binary form (`octree` module).
    Octree,
}

impl Default for BuildParams {
    fn default() -> Self {
        Self {
            leaf_size: 16,
            codebook_sizes: [4096, 4096, 64],
            color: true,
            beta: true,
            hierarchy: Hierarchy::TwoMeans,
            pca: PcaMode::Separate,
        }
    }
}

/// A tree gets at most one σ_p or σ_n class per this many nodes (and one σ_c class per four
/// times as many). The codebooks travel to every client at startup (12 B per σ_p class), so
/// 4096 classes for a 7 K-node bunny would cost about as much as its node records; measured on
/// the bunny, 426 classes instead of 4096 change PSNR by under 0.1 dB at every level.
pub const NODES_PER_CLASS: usize = 16;

impl BuildParams {
    /// The codebook sizes for a tree of `nodes` nodes: `codebook_sizes` capped at
    /// `nodes / NODES_PER_CLASS` (at least 64 for σ_p and σ_n, 8 for σ_c).
    pub fn codebook_sizes_for(&self, nodes: usize) -> [usize; 3] {
        let [p, n, c] = self.codebook_sizes;
        let cap = (nodes / NODES_PER_CLASS).max(64);
        let cap_c = (nodes / (4 * NODES_PER_CLASS)).max(8);
        [p.min(cap), n.min(cap), c.min(cap_c)]
    }

    /// Rejects settings outside the ranges the thesis and the code format allow.
    pub fn validate(&self) -> Result<(), BuildError> {
        if !LEAF_SIZE_RANGE.contains(&self.leaf_size) {
            return Err(BuildError::LeafSize(self.leaf_size));
        }
        let max = [
            MAX_SIGMA_P_CLASSES,
            MAX_SIGMA_N_CLASSES,
            MAX_SIGMA_C_CLASSES,
        ];
        if self
            .codebook_sizes
            .iter()
            .zip(max)
            .any(|(&size, max)| size == 0 || size > max)
        {
            return Err(BuildError::CodebookSizes(self.codebook_sizes));
        }
        Ok(())
    }
}

/// Why a tree could not be built.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum BuildError {
    #[error("the point cloud has no points")]
    Empty,
    #[error("leaf size {0} is outside {min}..={max}", min = LEAF_SIZE_RANGE.start(), max = LEAF_SIZE_RANGE.end())]
    LeafSize(usize),
    #[error("codebook sizes {0:?} must be 1..=4096, 1..=4096, 1..=64")]
    CodebookSizes([usize; 3]),
    #[error("{0} points exceed the 32-bit point index")]
    TooManyPoints(usize),
    #[error("point {index} has a non-finite position")]
    NonFinitePosition { index: usize },
    #[error("{what} has {found} entries for {expected} points")]
    LengthMismatch {
        what: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("tree depth {depth} exceeds the node-id limit of {MAX_DEPTH}")]
    TooDeep { depth: u32 },
}

/// What a build is doing, for progress bars: the CLI maps this onto indicatif without the
/// library depending on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildPhase {
    /// Top-down 2-means partitioning; `done` counts input points that reached a leaf.
    Split,
    /// Per-node PCA of position, normal and colour; `done` counts nodes.
    Statistics,
}

/// One progress report: `done` of `total` units of `phase`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BuildProgress {
    pub phase: BuildPhase,
    pub done: u64,
    pub total: u64,
}

/// The statistical point hierarchy in breadth-first order (index 0 = root), so siblings are
/// adjacent: the children of node `i` are `first_child[i]` and `first_child[i] + 1`.
#[derive(Clone, Debug, Default)]
pub struct SpTree {
    /// Float reference nodes (what the builder computed).
    pub nodes: Vec<SpNode>,
    /// Index of the first child; 0 for a leaf (the root is never a child).
    pub first_child: Vec<u32>,
    /// Index of the parent; `u32::MAX` for the root.
    pub parent: Vec<u32>,
    /// Input points each node represents.
    pub point_count: Vec<u32>,
    /// Start of the node's points in `point_order`: node `i` holds
    /// `point_order[point_start[i] .. point_start[i] + point_count[i]]`.
    pub point_start: Vec<u32>,
    /// Input point indices, permuted so every node's points are contiguous.
    pub point_order: Vec<u32>,
}

impl SpTree {
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub fn is_leaf(&self, node: usize) -> bool {
        self.first_child.get(node).is_none_or(|&c| c == 0)
    }

    /// Input point indices represented by `node`.
    pub fn points_of(&self, node: usize) -> &[u32] {
        let start = self.point_start.get(node).map_or(0, |&s| s as usize);
        let count = self.point_count.get(node).map_or(0, |&c| c as usize);
        self.point_order.get(start..start + count).unwrap_or(&[])
    }

    /// Level of every node (root = 0); BFS order makes one forward pass enough.
    pub fn depths(&self) -> Vec<u32> {
        let mut depth = vec![0u32; self.len()];
        for i in 1..self.len() {
            depth[i] = depth[self.parent[i] as usize] + 1;
        }
        depth
    }
}
