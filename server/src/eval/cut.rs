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

/// How a greedy cut ranks the nodes it may split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitPriority {
    /// Points × σ_p³²: the node's squared thickness (curved or noisy regions first). Best on
    /// the point-to-plane measure; on autzen-full it loses to level cuts on the thesis measure
    /// (vegetation is thick, the ground stays coarse).
    Thickness,
    /// Points × σ_p¹²: the node's squared size. A level cut with the bits moved to where
    /// nodes are large and full; better than level cuts on every measure on autzen-full
    /// (70.5 dB at 1.67 bits/vertex against 68.8 dB).
    Size,
}

/// A cut of at most `max_nodes` nodes grown from the root by always splitting the cut node
/// with the highest priority (`sigma[i]` = node i's σ_p). Unlike a level cut it spends bits
/// where the surface needs them. Breadth-first order.
pub fn greedy_cut(
    archive: &Archive,
    sigma: &[[f32; 3]],
    max_nodes: usize,
    priority: SplitPriority,
) -> Vec<usize> {
    use std::collections::BinaryHeap;
    #[derive(PartialEq)]
    struct Entry(f64, usize);
    impl Eq for Entry {}
    impl PartialOrd for Entry {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Entry {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            self.0.total_cmp(&o.0).then(o.1.cmp(&self.1))
        }
    }
    let score = |i: usize| {
        let s = sigma.get(i).copied().unwrap_or([0.0; 3]);
        let v = f64::from(match priority {
            SplitPriority::Thickness => s[2],
            SplitPriority::Size => s[0],
        });
        f64::from(archive.point_count(i)) * v * v
    };
    if archive.node_count() == 0 {
        return Vec::new();
    }
    let mut heap = BinaryHeap::from([Entry(score(0), 0)]);
    let mut in_cut = vec![false; archive.node_count()];
    in_cut[0] = true;
    let mut len = 1usize;
    while len < max_nodes {
        let Some(Entry(_, i)) = heap.pop() else { break };
        let Some([a, b]) = archive.children(i) else {
            continue; // a leaf stays
        };
        in_cut[i] = false;
        in_cut[a] = true;
        in_cut[b] = true;
        len += 1;
        heap.push(Entry(score(a), a));
        heap.push(Entry(score(b), b));
    }
    (0..archive.node_count()).filter(|&i| in_cut[i]).collect()
}
