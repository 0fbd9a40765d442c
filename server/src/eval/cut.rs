//! The cut a measure is taken at: every node at depth `level`, plus the leaves shallower than
//! it. Together these cover every input point exactly once, so generating each node's own point
//! count reproduces the input's point count.

use crate::archive::Archive;

/// Node indices of the cut at `level`, in breadth-first order. A level at or beyond the
/// deepest leaf gives all leaves.
pub fn cut_at_level(archive: &Archive, level: u32) -> Vec<usize> {
    (0..archive.node_count())
        .filter(|&i| {
            let depth = archive.depth(i);
            depth == level || (depth < level && archive.is_leaf(i))
        })
        .collect()
}
