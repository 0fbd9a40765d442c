//! The octree hierarchy of Table 6.3, for comparison with the 2-means tree: the same points,
//! node statistics and encoding, but every split halves the node's cell at its midpoint,
//! cycling x, y, z, so three binary levels make one octree level (the archive's tree is
//! binary). An empty half is skipped: the cell shrinks to the other half and the next axis is
//! tried, as an octree has no node for an empty child; a node that would have one non-empty
//! octant in a real octree is therefore merged with it (approximate: the real octree has one
//! more node there, which holds the same points).

use super::split::{PointRec, partition};

/// A node's axis-aligned cell and the axis its next split halves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
    pub axis: usize,
}

impl Cell {
    /// The bounding cube of `points` (an octree's root cell), splitting along x first.
    pub fn bounding_cube(points: &[[f32; 3]]) -> Cell {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let side = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
        let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        Cell {
            lo: centre.map(|c| c - 0.5 * side),
            hi: centre.map(|c| c + 0.5 * side),
            axis: 0,
        }
    }

    fn halves(&self) -> (f32, Cell, Cell) {
        let a = self.axis;
        let mid = 0.5 * (self.lo[a] + self.hi[a]);
        let next = (a + 1) % 3;
        let mut left = Cell {
            axis: next,
            ..*self
        };
        let mut right = left;
        left.hi[a] = mid;
        right.lo[a] = mid;
        (mid, left, right)
    }
}

/// Halves `cell` (skipping empty halves) until both sides hold points; partitions `recs` in
/// place and returns the split and the two child cells. `None` when the cell's sides have
/// all fallen to `min_side` (coincident points) first.
pub fn octree_split(
    recs: &mut [PointRec],
    mut cell: Cell,
    min_side: f32,
) -> Option<(usize, Cell, Cell)> {
    if recs.len() < 2 {
        return None;
    }
    loop {
        if (0..3).all(|k| !(cell.hi[k] - cell.lo[k] > min_side)) {
            return None;
        }
        let (mid, left, right) = cell.halves();
        let a = cell.axis;
        let k = partition(recs, |r| r.pos[a] < mid);
        if k == 0 {
            cell = right;
        } else if k == recs.len() {
            cell = left;
        } else {
            return Some((k, left, right));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::split::tests::recs;
    use super::*;

    #[test]
    fn splits_at_cell_midpoints_and_skips_empty_halves() {
        let pts = [
            [0.0, 0.0, 0.0],
            [0.1, 0.9, 0.0],
            [0.2, 0.1, 0.0],
            [1.0, 1.0, 1.0],
        ];
        let cube = Cell::bounding_cube(&pts);
        assert_eq!((cube.lo, cube.hi), ([0.0; 3], [1.0; 3]));
        let mut r = recs(&pts);
        let (k, left, right) = octree_split(&mut r, cube, 1e-6).expect("splits");
        assert_eq!(k, 3);
        assert!(r[..3].iter().all(|p| p.pos[0] < 0.5) && r[3].pos[0] >= 0.5);
        assert_eq!((left.hi[0], right.lo[0], left.axis), (0.5, 0.5, 1));
        // The left three: y splits them (0.9 against 0.0, 0.1).
        let (k, l2, _) = octree_split(&mut r[..3], left, 1e-6).expect("splits");
        assert_eq!(k, 2);
        assert_eq!((l2.hi[1], l2.axis), (0.5, 2));
        // Two points in one corner: the empty halves shrink the cell until they part.
        let mut close = recs(&[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]);
        let (k, l, r2) = octree_split(&mut close, cube, 1e-6).expect("splits");
        assert_eq!(k, 1);
        assert!(l.hi[0] <= 0.01 && r2.lo[0] <= 0.01 && l.hi[0] - l.lo[0] < 0.02);
        // Coincident points cannot be split.
        let mut same = recs(&[[0.3; 3], [0.3; 3]]);
        assert!(octree_split(&mut same, cube, 1e-6).is_none());
    }
}
