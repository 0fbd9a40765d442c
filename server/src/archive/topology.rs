//! Checks and derived lookups of the tree stored in an archive: the `first_child` array in
//! breadth-first order and the per-node point counts. A valid array gives every node but the
//! root exactly one parent that comes before it, so the tree is connected and acyclic; the
//! reader derives parents, heap ids and depths from it in one O(n) pass, and because heap ids
//! grow along breadth-first order the id → index lookup is a binary search with no extra table.

use cas_protocol::NodeId;
use cas_protocol::node_id::MAX_DEPTH;

/// Lookups derived from a validated topology.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    /// `u32::MAX` for the root.
    pub parent: Vec<u32>,
    /// Heap ids, strictly increasing with the index.
    pub node_ids: Vec<NodeId>,
    pub leaf_count: u32,
    pub max_depth: u32,
}

/// What is wrong with a topology, and which section shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct TopologyError {
    pub section: &'static str,
    pub message: String,
}

fn topo_err(message: String) -> TopologyError {
    TopologyError {
        section: "topology",
        message,
    }
}

fn count_err(message: String) -> TopologyError {
    TopologyError {
        section: "point counts",
        message,
    }
}

/// Validates `first_child` (0 = leaf) and derives parents, heap ids, leaf count and depth.
///
/// Rules: the internal nodes, in index order, have first children 1, 3, 5, … (siblings adjacent,
/// children in breadth-first order), each first child is after its parent, and the last pair
/// ends at the last node.
pub fn derive(first_child: &[u32]) -> Result<Topology, TopologyError> {
    let n = first_child.len();
    if n == 0 {
        return Err(topo_err("the tree has no nodes".into()));
    }
    let mut parent = vec![u32::MAX; n];
    let mut node_ids = vec![NodeId(0); n];
    node_ids[0] = NodeId::ROOT;
    let mut next_child: usize = 1;
    let mut leaf_count: u32 = 0;
    let mut max_depth: u32 = 0;
    for (i, &fc) in first_child.iter().enumerate() {
        let depth = node_ids[i].depth().unwrap_or(0);
        max_depth = max_depth.max(depth);
        if fc == 0 {
            leaf_count += 1;
            continue;
        }
        let fc = fc as usize;
        if fc + 1 >= n {
            return Err(topo_err(format!(
                "node {i}: children {fc} and {} are outside the {n} nodes",
                fc + 1
            )));
        }
        if fc <= i {
            return Err(topo_err(format!(
                "node {i}: first child {fc} does not come after it (the tree would have a cycle)"
            )));
        }
        if fc != next_child {
            return Err(topo_err(format!(
                "node {i}: first child is {fc}, expected {next_child} (children must be adjacent \
                 pairs in breadth-first order)"
            )));
        }
        let [a, b] = node_ids[i].children().ok_or_else(|| {
            topo_err(format!(
                "node {i}: children would be deeper than level {MAX_DEPTH}"
            ))
        })?;
        node_ids[fc] = a;
        node_ids[fc + 1] = b;
        parent[fc] = i as u32;
        parent[fc + 1] = i as u32;
        next_child += 2;
    }
    if next_child != n {
        return Err(topo_err(format!(
            "the internal nodes have children up to node {}, but there are {n} nodes",
            next_child - 1
        )));
    }
    Ok(Topology {
        parent,
        node_ids,
        leaf_count,
        max_depth,
    })
}

/// Checks that every leaf holds a point, every internal node holds exactly the points of its two
/// children, and the root holds all `input_points`.
pub fn check_counts(
    first_child: &[u32],
    point_count: &[u32],
    input_points: u64,
) -> Result<(), TopologyError> {
    if point_count.len() != first_child.len() {
        return Err(count_err(format!(
            "{} counts for {} nodes",
            point_count.len(),
            first_child.len()
        )));
    }
    for (i, &fc) in first_child.iter().enumerate() {
        let count = u64::from(point_count[i]);
        if fc == 0 {
            if count == 0 {
                return Err(count_err(format!("leaf {i} holds no points")));
            }
            continue;
        }
        let fc = fc as usize;
        let sum = u64::from(point_count[fc]) + u64::from(point_count[fc + 1]);
        if sum != count {
            return Err(count_err(format!(
                "node {i} holds {count} points but its children {fc}, {} hold {sum}",
                fc + 1
            )));
        }
    }
    if u64::from(point_count[0]) != input_points {
        return Err(count_err(format!(
            "the root holds {} points but the model header says {input_points} input points",
            point_count[0]
        )));
    }
    Ok(())
}

/// Start of each node's range in the point map: the root at 0, a first child at its parent's
/// start, a second child right after its sibling.
pub fn point_starts(first_child: &[u32], point_count: &[u32]) -> Vec<u32> {
    let mut start = vec![0u32; first_child.len()];
    for (i, &fc) in first_child.iter().enumerate() {
        if fc != 0 {
            let fc = fc as usize;
            start[fc] = start[i];
            start[fc + 1] = start[i] + point_count[fc];
        }
    }
    start
}

/// Checks that `map` is a permutation of `0..map.len()`.
pub fn check_permutation(map: &[u32]) -> Result<(), String> {
    let mut seen = vec![false; map.len()];
    for (slot, &v) in map.iter().enumerate() {
        match seen.get_mut(v as usize) {
            Some(s) if !*s => *s = true,
            Some(_) => return Err(format!("entry {slot}: input point {v} appears twice")),
            None => {
                return Err(format!(
                    "entry {slot}: input point {v} is outside the {} input points",
                    map.len()
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derives_parents_ids_and_depth() {
        // 0 → (1, 2); 2 → (3, 4)
        let t = derive(&[1, 0, 3, 0, 0]).unwrap();
        assert_eq!(t.parent, vec![u32::MAX, 0, 0, 2, 2]);
        assert_eq!(t.node_ids, [1, 2, 3, 6, 7].map(NodeId).to_vec());
        assert_eq!((t.leaf_count, t.max_depth), (3, 2));
        assert_eq!(
            point_starts(&[1, 0, 3, 0, 0], &[10, 4, 6, 2, 4]),
            vec![0, 0, 4, 4, 6]
        );
    }

    #[test]
    fn refuses_bad_topologies() {
        assert!(derive(&[]).is_err());
        assert!(derive(&[1, 0]).is_err(), "child pair out of range");
        assert!(derive(&[1, 0, 0, 0]).is_err(), "unreachable node");
        assert!(derive(&[1, 1, 0, 0, 0]).is_err(), "self cycle");
        assert!(derive(&[3, 0, 0, 0, 0]).is_err(), "not breadth-first");
    }

    #[test]
    fn refuses_bad_counts_and_maps() {
        assert!(check_counts(&[1, 0, 0], &[3, 1, 2], 3).is_ok());
        assert!(check_counts(&[1, 0, 0], &[3, 1, 1], 3).is_err());
        assert!(check_counts(&[1, 0, 0], &[3, 3, 0], 3).is_err());
        assert!(check_counts(&[1, 0, 0], &[3, 1, 2], 4).is_err());
        assert!(check_permutation(&[2, 0, 1]).is_ok());
        assert!(check_permutation(&[2, 2, 1]).is_err());
        assert!(check_permutation(&[3, 0, 1]).is_err());
    }
}
