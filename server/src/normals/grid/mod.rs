//! All-points k-nearest-neighbour search on a uniform grid. Points are sorted along a Z-order
//! curve; the grid level is chosen so an occupied cell holds at least 8 points on average, and
//! each cell gathers the points of its 3×3×3 block once and answers all its points' queries
//! from that list. A query is exact when its k-th distance lies inside the block (no closer
//! point can be outside it); the few that are not (sparse regions, scan borders) are asked
//! again over wider blocks, and isolated points on coarser levels of the same grid ([`wide`]).
//! Within a cell, the previous query's k-th distance plus the step between the two points
//! bounds the current one, which skips most candidates. About 4× faster here than one kiddo
//! kd-tree query per point, and it costs 16 bytes a point (sorted copy and index) plus the
//! cell table.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use rayon::prelude::*;

mod codes;
mod wide;

use codes::{choose_level, morton};

/// Bits per axis of the Z-order code (63 bits in all).
const MORTON_BITS: u32 = 21;

/// The chosen level is the finest whose occupied cells hold at least this many points on
/// average: then a 3×3×3 block on a surface usually holds the 17 nearest.
const MIN_POINTS_PER_CELL: f64 = 8.0;

/// Widest block (in cells from the centre) tried for queries the 3×3×3 block left unsure.
pub(crate) const MAX_RING: u32 = 4;

/// Most candidates one block may hold. Beyond that (a dense cluster inside a much sparser
/// cloud, so the grid is too coarse there) the grid search would turn quadratic, and those
/// queries go to a kd-tree instead.
pub(crate) const MAX_CANDIDATES: usize = 1 << 15;

/// Why a query was not answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Unsure {
    /// The block could not prove the answer; a wider one may.
    Wider,
    /// The block holds more than [`MAX_CANDIDATES`] points.
    Dense,
}

/// Hasher for cell keys, which are Z-order codes: one multiply mixes them enough.
#[derive(Default)]
pub(crate) struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0 ^ (self.0 >> 29)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = v.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

pub(crate) struct Grid {
    /// Points in Z-order, and their indices in the caller's array.
    sorted: Vec<[f32; 3]>,
    index: Vec<u32>,
    /// Cell `c` holds sorted points `cell_start[c]..cell_start[c + 1]`.
    cell_start: Vec<u32>,
    cell_coords: Vec<[u32; 3]>,
    cells: HashMap<u64, u32, BuildHasherDefault<CellHasher>>,
    /// Points left out as duplicates: (point, sorted index of the first kept point with the
    /// same code).
    excess: Vec<(u32, u32)>,
    origin: [f32; 3],
    /// Size of the grid's cube (all levels).
    grid_extent: f32,
    /// The chosen level: 2^level cells per axis.
    level: u32,
    cell_size: f32,
    /// Cells per axis at the chosen level.
    cells_per_axis: u32,
}

/// A coarser level of the same grid: in Z-order its cells are runs of the fine cells, so it
/// needs only a table from cell code to point range.
pub(crate) struct CoarseLevel {
    cells: HashMap<u64, (u32, u32), BuildHasherDefault<CellHasher>>,
    cell_size: f32,
    cells_per_axis: u32,
}

/// Cells of one level, as `gather` needs them.
#[derive(Clone, Copy)]
struct LevelView<'g> {
    fine: Option<&'g Grid>,
    coarse: Option<&'g CoarseLevel>,
    cell_size: f32,
    cells_per_axis: u32,
}

impl LevelView<'_> {
    fn range(&self, code: u64) -> Option<(usize, usize)> {
        if let Some(grid) = self.fine {
            let &c = grid.cells.get(&code)?;
            return Some((
                grid.cell_start[c as usize] as usize,
                grid.cell_start[c as usize + 1] as usize,
            ));
        }
        let &(start, end) = self.coarse?.cells.get(&code)?;
        Some((start as usize, end as usize))
    }
}

/// Reusable per-thread buffers of the queries (candidates in structure-of-arrays form so the
/// distance loop vectorises).
#[derive(Default)]
pub(crate) struct QueryBuffers {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    ids: Vec<u32>,
    /// Per gathered cell: candidate range, the cell's lower corner and its size.
    blocks: Vec<(usize, usize, [f32; 3], f32)>,
    nearest: Vec<(f32, u32)>,
    found: Vec<u32>,
}

impl Grid {
    /// Builds the grid. Points sharing a finest-level code (closer than 2⁻²¹ of the extent:
    /// duplicates, in practice) beyond `keep_per_code` are left out of the candidates, so a
    /// pile of identical points cannot make the search quadratic; see [`Self::excess`].
    pub(crate) fn new(positions: &[[f32; 3]], keep_per_code: usize) -> Self {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in positions {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let extent = (0..3)
            .map(|a| hi[a] - lo[a])
            .fold(0.0f32, f32::max)
            .max(f32::MIN_POSITIVE);
        // Slightly larger than the extent so the top coordinate stays inside the grid.
        let grid_extent = extent * (1.0 + 1e-6);
        let scale = (1u32 << MORTON_BITS) as f32 / grid_extent;
        let top = (1u32 << MORTON_BITS) - 1;
        let coord = |p: &[f32; 3]| [0, 1, 2].map(|a| (((p[a] - lo[a]) * scale) as u32).min(top));
        let mut keyed: Vec<(u64, u32)> = positions
            .par_iter()
            .enumerate()
            .map(|(i, p)| (morton(coord(p)), i as u32))
            .collect();
        keyed.par_sort_unstable();
        let mut excess = Vec::new();
        let mut run_start = 0;
        let mut kept = 0;
        for j in 0..keyed.len() {
            if j == 0 || keyed[j].0 != keyed[j - 1].0 {
                run_start = kept;
            }
            if kept - run_start < keep_per_code.max(1) {
                keyed[kept] = keyed[j];
                kept += 1;
            } else {
                excess.push((keyed[j].1, run_start as u32));
            }
        }
        keyed.truncate(kept);
        let level = choose_level(&keyed, keyed.len());
        let shift = 3 * (MORTON_BITS - level);
        let mut cell_start = Vec::new();
        let mut cell_coords = Vec::new();
        let mut cells = HashMap::default();
        let mut previous = None;
        for (j, &(key, i)) in keyed.iter().enumerate() {
            let cell_key = key >> shift;
            if previous != Some(cell_key) {
                previous = Some(cell_key);
                cells.insert(cell_key, cell_start.len() as u32);
                cell_start.push(j as u32);
                cell_coords.push(coord(&positions[i as usize]).map(|v| v >> (MORTON_BITS - level)));
            }
        }
        cell_start.push(keyed.len() as u32);
        let index: Vec<u32> = keyed.iter().map(|&(_, i)| i).collect();
        drop(keyed);
        let sorted = index.iter().map(|&i| positions[i as usize]).collect();
        Self {
            sorted,
            index,
            cell_start,
            cell_coords,
            cells,
            excess,
            origin: lo,
            grid_extent,
            level,
            cell_size: grid_extent / (1u32 << level) as f32,
            cells_per_axis: 1 << level,
        }
    }

    pub(crate) fn cell_count(&self) -> usize {
        self.cell_coords.len()
    }

    fn fine_view(&self) -> LevelView<'_> {
        LevelView {
            fine: Some(self),
            coarse: None,
            cell_size: self.cell_size,
            cells_per_axis: self.cells_per_axis,
        }
    }

    /// Gathers the points of all cells within `ring` cells of `c` into the buffers.
    /// Returns false, leaving the buffers incomplete, when the block holds more than
    /// [`MAX_CANDIDATES`] points (a dense cluster inside a sparse cloud).
    fn gather(&self, view: LevelView, c: [u32; 3], ring: u32, buffers: &mut QueryBuffers) -> bool {
        let QueryBuffers {
            xs,
            ys,
            zs,
            ids,
            blocks,
            ..
        } = buffers;
        for v in [&mut *xs, &mut *ys, &mut *zs] {
            v.clear();
        }
        ids.clear();
        blocks.clear();
        let lo = c.map(|v| v.saturating_sub(ring));
        let hi = c.map(|v| (v + ring).min(view.cells_per_axis - 1));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let Some((first, last)) = view.range(morton([x, y, z])) else {
                        continue;
                    };
                    let start = ids.len();
                    if start + (last - first) > MAX_CANDIDATES {
                        return false;
                    }
                    for j in first..last {
                        let p = self.sorted[j];
                        xs.push(p[0]);
                        ys.push(p[1]);
                        zs.push(p[2]);
                        ids.push(self.index[j]);
                    }
                    let corner = [x, y, z];
                    let corner =
                        [0, 1, 2].map(|a| self.origin[a] + corner[a] as f32 * view.cell_size);
                    blocks.push((start, ids.len(), corner, view.cell_size));
                }
            }
        }
        buffers.nearest.resize(buffers.ids.len(), (0.0, 0));
        true
    }

    /// Distance from `q` to the nearest face of the block of cells `c ± ring` that has points
    /// beyond it (the grid's outer faces have none).
    fn safe_radius(&self, view: LevelView, c: [u32; 3], ring: u32, q: [f32; 3]) -> f32 {
        let mut safe = f32::INFINITY;
        for a in 0..3 {
            if c[a] > ring {
                safe = safe.min(q[a] - (self.origin[a] + (c[a] - ring) as f32 * view.cell_size));
            }
            if c[a] + ring + 1 < view.cells_per_axis {
                safe = safe.min(self.origin[a] + (c[a] + ring + 1) as f32 * view.cell_size - q[a]);
            }
        }
        safe.max(0.0)
    }

    /// The k nearest of `q` among the gathered candidates within `bound` (squared), nearest
    /// first, if they are provably the k nearest of the cloud (inside the `safe` radius).
    fn select<'b>(
        &self,
        q: [f32; 3],
        k: usize,
        bound: f32,
        safe: f32,
        buffers: &'b mut QueryBuffers,
    ) -> Option<(&'b [u32], f32)> {
        let QueryBuffers {
            xs,
            ys,
            zs,
            ids,
            blocks,
            nearest,
            found,
        } = buffers;
        let mut len = 0;
        for &(start, end, lo, size) in blocks.iter() {
            let box_d2: f32 = (0..3)
                .map(|a| (lo[a] - q[a]).max(q[a] - (lo[a] + size)).max(0.0).powi(2))
                .sum();
            if box_d2 > bound {
                continue;
            }
            for t in start..end {
                let (dx, dy, dz) = (xs[t] - q[0], ys[t] - q[1], zs[t] - q[2]);
                let d = dx * dx + dy * dy + dz * dz;
                // Branch-free append: always write, advance only when inside the bound.
                nearest[len] = (d, ids[t]);
                len += usize::from(d <= bound);
            }
        }
        let whole_cloud = ids.len() == self.sorted.len();
        if len < k && !whole_cloud {
            return None;
        }
        let candidates = &mut nearest[..len];
        let kk = k.min(len);
        if kk < len {
            candidates.select_nth_unstable_by(kk - 1, |a, b| a.0.total_cmp(&b.0));
        }
        let best = &mut candidates[..kk];
        best.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let kth = best.last().map_or(0.0, |n| n.0);
        if !whole_cloud && !(kth <= safe * safe) {
            return None;
        }
        found.clear();
        found.extend(best.iter().map(|n| n.1));
        Some((found, kth.sqrt()))
    }

    /// Answers the k-nearest query (the point itself included) of every point of cell `cell`
    /// from its 3×3×3 block. `emit(i, neighbours)` receives the caller's index and the
    /// neighbours' indices, nearest first, when exact; `emit_unsure(i, Unsure::Wider)` when a
    /// wider block may settle it, `Unsure::Dense` when the block is too full to search.
    pub(crate) fn query_cell(
        &self,
        cell: usize,
        k: usize,
        buffers: &mut QueryBuffers,
        mut emit: impl FnMut(u32, &[u32]),
        mut emit_unsure: impl FnMut(u32, Unsure),
    ) {
        let c = self.cell_coords[cell];
        let points = self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize;
        if !self.gather(self.fine_view(), c, 1, buffers) {
            for j in points {
                emit_unsure(self.index[j], Unsure::Dense);
            }
            return;
        }
        // The previous query's k nearest are all within r_prev + |q − q_prev| of q.
        let mut previous: Option<([f32; 3], f32)> = None;
        for j in self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize {
            let q = self.sorted[j];
            let bound = previous.map_or(f32::INFINITY, |(p, r)| {
                let step =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                // Widened a little against rounding, so the bound never excludes a neighbour.
                let r = (r + step) * (1.0 + 1e-5) + f32::MIN_POSITIVE;
                r * r
            });
            match self.select(
                q,
                k,
                bound,
                self.safe_radius(self.fine_view(), c, 1, q),
                buffers,
            ) {
                Some((found, kth)) => {
                    previous = Some((q, kth));
                    emit(self.index[j], found);
                }
                None => {
                    previous = None;
                    emit_unsure(self.index[j], Unsure::Wider);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
