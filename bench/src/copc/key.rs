//! Voxel keys, the EPT/COPC names of octree nodes: a level and a cell in that level's grid.
//! Pure integer math; the cube a key stands for is [`super::read::CopcFile::node_cube`].

use std::fmt;

/// EPT/COPC octree address: `level` and the cell (x, y, z) in a 2^level grid over the cube.
/// Ordered level first, so a `BTreeMap` walks the tree top-down.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct VoxelKey {
    pub level: i32,
    pub x: i32,
    pub y: i32,
    pub z: i32,
}

impl VoxelKey {
    pub const ROOT: VoxelKey = VoxelKey {
        level: 0,
        x: 0,
        y: 0,
        z: 0,
    };
    /// Deepest level accepted: cell coordinates must fit an i32 (2^30 cells per axis is far
    /// beyond any real file; COPC writers stop near 20).
    pub const MAX_LEVEL: i32 = 30;

    /// Level in 0..=MAX_LEVEL and every coordinate in 0..2^level.
    pub fn is_valid(self) -> bool {
        if !(0..=Self::MAX_LEVEL).contains(&self.level) {
            return false;
        }
        let cells = 1i64 << self.level;
        [self.x, self.y, self.z]
            .iter()
            .all(|&c| (0..cells).contains(&i64::from(c)))
    }

    /// The key one level up; `None` for the root (or an invalid level).
    pub fn parent(self) -> Option<VoxelKey> {
        (self.level > 0).then_some(VoxelKey {
            level: self.level - 1,
            x: self.x >> 1,
            y: self.y >> 1,
            z: self.z >> 1,
        })
    }

    /// The eight keys one level down (x bit 0, y bit 1, z bit 2 of the index, as in EPT).
    pub fn children(self) -> [VoxelKey; 8] {
        std::array::from_fn(|i| {
            let bit = |b: usize| i32::from((i >> b) & 1 == 1);
            VoxelKey {
                level: self.level + 1,
                x: self.x * 2 + bit(0),
                y: self.y * 2 + bit(1),
                z: self.z * 2 + bit(2),
            }
        })
    }

    /// Whether `other` is this key or one of its descendants.
    pub fn contains(self, other: VoxelKey) -> bool {
        let Some(down) = other
            .level
            .checked_sub(self.level)
            .filter(|d| (0..32).contains(d))
        else {
            return false;
        };
        other.x >> down == self.x && other.y >> down == self.y && other.z >> down == self.z
    }
}

impl fmt::Display for VoxelKey {
    /// EPT's file naming, `level-x-y-z`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}-{}-{}", self.level, self.x, self.y, self.z)
    }
}
