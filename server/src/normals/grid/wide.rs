//! The queries the cell pass leaves: duplicates left out of the candidates, then wider blocks
//! ring by ring on the chosen level, then coarser levels of the same grid for isolated points.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use super::{CellHasher, CoarseLevel, Grid, LevelView, MAX_RING, QueryBuffers, Unsure, morton};

impl Grid {
    /// Points left out as duplicates, each with `count` of the kept points that share its
    /// position (its neighbours at distance ~0), appended after the point itself.
    pub(crate) fn excess_neighbours(&self, count: usize, mut emit: impl FnMut(u32, &[u32])) {
        let mut found = Vec::with_capacity(count + 1);
        for &(i, first) in &self.excess {
            found.clear();
            found.push(i);
            let first = first as usize;
            found.extend(&self.index[first..(first + count).min(self.index.len())]);
            emit(i, &found);
        }
    }

    /// The level `levels_up` coarser than the chosen one (cells 2^levels_up times wider).
    pub(crate) fn coarse_level(&self, levels_up: u32) -> CoarseLevel {
        let levels_up = levels_up.min(self.level);
        let mut cells: HashMap<u64, (u32, u32), BuildHasherDefault<CellHasher>> =
            HashMap::default();
        for (c, coords) in self.cell_coords.iter().enumerate() {
            let code = morton(coords.map(|v| v >> levels_up));
            let (start, end) = (self.cell_start[c], self.cell_start[c + 1]);
            cells
                .entry(code)
                .and_modify(|r| r.1 = end)
                .or_insert((start, end));
        }
        let cells_per_axis = 1u32 << (self.level - levels_up);
        CoarseLevel {
            cells,
            cell_size: self.grid_extent / cells_per_axis as f32,
            cells_per_axis,
        }
    }

    /// Answers one query over blocks widened ring by ring up to [`MAX_RING`] on the chosen
    /// level.
    pub(crate) fn query_point<'b>(
        &self,
        q: [f32; 3],
        k: usize,
        buffers: &'b mut QueryBuffers,
    ) -> Result<&'b [u32], Unsure> {
        for ring in 2..=MAX_RING {
            if self.query_in(self.fine_view(), q, ring, k, buffers)? {
                return Ok(&buffers.found);
            }
        }
        Err(Unsure::Wider)
    }

    /// Answers one query on coarser and coarser levels (each holds the previous one's block);
    /// it settles at the latest on level 0, which holds the whole cloud, unless a block gets
    /// too full first (`Unsure::Dense`).
    pub(crate) fn query_isolated<'b>(
        &self,
        q: [f32; 3],
        k: usize,
        coarse: &[CoarseLevel],
        buffers: &'b mut QueryBuffers,
    ) -> Result<&'b [u32], Unsure> {
        for level in coarse {
            let view = LevelView {
                fine: None,
                coarse: Some(level),
                cell_size: level.cell_size,
                cells_per_axis: level.cells_per_axis,
            };
            if self.query_in(view, q, 2, k, buffers)? {
                return Ok(&buffers.found);
            }
        }
        Err(Unsure::Wider)
    }

    /// One query over the block `ring` cells around `q`'s cell of `view`; true when exact.
    fn query_in(
        &self,
        view: LevelView,
        q: [f32; 3],
        ring: u32,
        k: usize,
        buffers: &mut QueryBuffers,
    ) -> Result<bool, Unsure> {
        let c = [0, 1, 2].map(|a| {
            (((q[a] - self.origin[a]) / view.cell_size).max(0.0) as u32)
                .min(view.cells_per_axis - 1)
        });
        if !self.gather(view, c, ring, buffers) {
            return Err(Unsure::Dense);
        }
        let safe = self.safe_radius(view, c, ring, q);
        Ok(self.select(q, k, f32::INFINITY, safe, buffers).is_some())
    }

    /// The coarser levels [`Self::query_isolated`] walks: every second level up to level 0.
    pub(crate) fn coarse_levels(&self) -> Vec<CoarseLevel> {
        let mut levels: Vec<CoarseLevel> = (1..=self.level / 2)
            .map(|m| self.coarse_level(2 * m))
            .collect();
        if self.level % 2 == 1 || levels.is_empty() {
            levels.push(self.coarse_level(self.level));
        }
        levels
    }
}
