//! Node ids of a binary tree in heap numbering: the root is 1, the children of `n` are `2n` and
//! `2n + 1`, its parent `n / 2`. A split or a merge on the wire therefore names one id and the
//! other ids follow without extra bytes. The builder keeps the tree depth under 63, so a `u64`
//! always suffices.

use serde::{Deserialize, Serialize};

/// Heap-numbered id of a tree node (root = 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct NodeId(pub u64);

/// Deepest level a node id can name (the root is level 0).
pub const MAX_DEPTH: u32 = 62;

impl NodeId {
    pub const ROOT: NodeId = NodeId(1);

    /// Level of the node: 0 for the root. `None` for the invalid id 0.
    pub fn depth(self) -> Option<u32> {
        if self.0 == 0 {
            None
        } else {
            Some(63 - self.0.leading_zeros())
        }
    }

    /// The two children, or `None` when they would exceed [`MAX_DEPTH`] or the id is invalid.
    pub fn children(self) -> Option<[NodeId; 2]> {
        match self.depth() {
            Some(d) if d < MAX_DEPTH => Some([NodeId(self.0 << 1), NodeId((self.0 << 1) | 1)]),
            _ => None,
        }
    }

    /// The parent, or `None` for the root (and the invalid id 0).
    pub fn parent(self) -> Option<NodeId> {
        if self.0 > 1 {
            Some(NodeId(self.0 >> 1))
        } else {
            None
        }
    }

    /// The other child of this node's parent.
    pub fn sibling(self) -> Option<NodeId> {
        if self.0 > 1 {
            Some(NodeId(self.0 ^ 1))
        } else {
            None
        }
    }

    pub fn is_valid(self) -> bool {
        self.0 != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heap_numbering() {
        assert_eq!(NodeId::ROOT.depth(), Some(0));
        assert_eq!(NodeId::ROOT.children(), Some([NodeId(2), NodeId(3)]));
        assert_eq!(NodeId(3).parent(), Some(NodeId::ROOT));
        assert_eq!(NodeId(5).sibling(), Some(NodeId(4)));
        assert_eq!(NodeId::ROOT.parent(), None);
        assert_eq!(NodeId(0).depth(), None);
        assert_eq!(NodeId(1 << 62).depth(), Some(62));
        assert_eq!(NodeId(1 << 62).children(), None);
    }
}
