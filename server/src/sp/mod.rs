//! INTERFACE (owned by the builder helper; keep `SpTree` and `BuildParams`).

use cas_protocol::SpNode;

/// Builder settings (CLI `build`).
#[derive(Clone, Debug)]
pub struct BuildParams {
    /// Stop splitting at nodes with fewer points than this (6..=30, default 16).
    pub leaf_size: usize,
    /// Codebook sizes for σ_p, σ_n, σ_c (≤ 4096, 4096, 64).
    pub codebook_sizes: [usize; 3],
    /// Build colour Gaussians when the input has colour.
    pub color: bool,
}

impl Default for BuildParams {
    fn default() -> Self {
        Self { leaf_size: 16, codebook_sizes: [4096, 4096, 64], color: true }
    }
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
