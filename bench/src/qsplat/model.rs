//! The decoded QSplat tree: every node of the file in one flat breadth-first `Vec` (root at 0),
//! with its decoded sphere, normal, cone code, colour, children and the byte cost of its child
//! group, plus the counts and bounds the tests and the streaming model need.

use std::ops::Range;

use glam::Vec3;

/// Bytes of a tree fragment's header; the root group follows it.
pub const HEADER_BYTES: usize = 40;
/// Bytes of the optional offset word at the start of a group whose nodes have children.
pub const OFFSET_WORD_BYTES: usize = 4;

/// One decoded node. The root has no record of its own (its sphere is in the header), so its
/// `normal` is a placeholder (+Z) and its `cone_code` is 3, "never back-face cull".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QsNode {
    /// Decoded sphere centre, in the model's coordinates.
    pub center: [f32; 3],
    /// Decoded sphere radius.
    pub radius: f32,
    /// Decoded unit normal.
    pub normal: [f32; 3],
    /// Normal-cone code 0..=3 ([`super::normal_code::cone_sin_bound`]); 0 on every leaf.
    pub cone_code: u8,
    /// RGB, decoded from 565 by repeating the top bits, when the file has colour.
    pub color: Option<[u8; 3]>,
    /// Index of the first child in [`QsModel::nodes`]; the children are consecutive.
    pub first_child: u32,
    /// 0 for a leaf, else 2..=4 (the root may have 1..=4).
    pub child_count: u8,
    /// 0 at the root.
    pub depth: u32,
    /// Bytes of this node's child group in the file: the offset word when there is one, plus
    /// one record per child. 0 for a leaf.
    pub group_bytes: u32,
    /// File position of that group (its offset word, else its first record). 0 for a leaf.
    pub group_at_byte: u32,
    /// Whether the group starts with an offset word (some child has children).
    pub group_has_offset: bool,
}

impl QsNode {
    pub fn is_leaf(&self) -> bool {
        self.child_count == 0
    }

    /// Indices of the children in [`QsModel::nodes`].
    pub fn children(&self) -> Range<usize> {
        let first = self.first_child as usize;
        first..first + usize::from(self.child_count)
    }

    pub fn center_vec(&self) -> Vec3 {
        Vec3::from(self.center)
    }

    pub fn normal_vec(&self) -> Vec3 {
        Vec3::from(self.normal)
    }
}

/// The counts the README tabulates per file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QsCounts {
    /// Nodes including the root.
    pub nodes: usize,
    /// Records in the file: every node but the root.
    pub records: usize,
    pub leaves: usize,
    /// Interior nodes including the root (= groups).
    pub interior: usize,
    /// Interior nodes with 2, 3 and 4 children, the root left out.
    pub interior_by_children: [usize; 3],
    pub groups_with_offset: usize,
    /// Groups whose nodes are all leaves (no offset word).
    pub leaf_only_groups: usize,
    /// Largest node depth, the root at 0.
    pub depth: u32,
}

/// A parsed `.qs` file ([`QsModel::parse`], [`QsModel::open`]).
#[derive(Clone, Debug, PartialEq)]
pub struct QsModel {
    pub(super) nodes: Vec<QsNode>,
    pub(super) has_color: bool,
    pub(super) file_bytes: usize,
    pub(super) fragment_at_byte: usize,
    pub(super) fragment_bytes: usize,
    pub(super) padding_bytes: usize,
    pub(super) comments: Vec<String>,
}

impl QsModel {
    /// Every node, breadth first, root at 0.
    pub fn nodes(&self) -> &[QsNode] {
        &self.nodes
    }

    pub fn root(&self) -> &QsNode {
        // `parse` never returns a model without its root.
        &self.nodes[0]
    }

    pub fn has_color(&self) -> bool {
        self.has_color
    }

    /// Bytes of one record: 4, or 6 with colour.
    pub fn record_bytes(&self) -> usize {
        if self.has_color { 6 } else { 4 }
    }

    /// Length of the whole file.
    pub fn file_bytes(&self) -> usize {
        self.file_bytes
    }

    /// Where the tree fragment starts (after any comment fragments).
    pub fn fragment_at_byte(&self) -> usize {
        self.fragment_at_byte
    }

    /// Filler bytes after the last group, up to the fragment's 4-byte boundary.
    pub fn padding_bytes(&self) -> usize {
        self.padding_bytes
    }

    /// Header plus every group: what a client fetching the whole tree reads.
    pub fn tree_bytes(&self) -> usize {
        self.fragment_bytes - self.padding_bytes
    }

    /// The header plus the root's group: what any view costs first.
    pub fn startup_bytes(&self) -> usize {
        HEADER_BYTES + self.root().group_bytes as usize
    }

    /// Texts of the comment fragments, in file order.
    pub fn comments(&self) -> &[String] {
        &self.comments
    }

    pub fn counts(&self) -> QsCounts {
        let mut c = QsCounts {
            nodes: self.nodes.len(),
            records: self.nodes.len().saturating_sub(1),
            ..QsCounts::default()
        };
        for (i, n) in self.nodes.iter().enumerate() {
            c.depth = c.depth.max(n.depth);
            if n.is_leaf() {
                c.leaves += 1;
                continue;
            }
            c.interior += 1;
            if n.group_has_offset {
                c.groups_with_offset += 1;
            } else {
                c.leaf_only_groups += 1;
            }
            if i != 0 && (2..=4).contains(&n.child_count) {
                c.interior_by_children[usize::from(n.child_count) - 2] += 1;
            }
        }
        c
    }

    /// Axis-aligned bounds (min, max) of the decoded leaf centres.
    pub fn leaf_bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for n in self.nodes.iter().filter(|n| n.is_leaf()) {
            lo = lo.min(n.center_vec());
            hi = hi.max(n.center_vec());
        }
        (lo, hi)
    }

    /// Centre and half diagonal of [`Self::leaf_bounds`]: the frame test cameras are placed in.
    pub fn frame(&self) -> (Vec3, f32) {
        let (lo, hi) = self.leaf_bounds();
        ((lo + hi) * 0.5, (hi - lo).length() * 0.5)
    }
}
