//! All-points k-nearest-neighbour search on a uniform grid. Points are sorted along a Z-order
//! curve; the grid level is chosen so an occupied cell holds at least 8 points on average, and
//! each cell gathers the points of its 3×3×3 block once and answers all its points' queries
//! from that list. A query is exact when its k-th distance lies inside the block (no closer
//! point can be outside it); the few that are not (sparse regions, scan borders) are asked
//! again over wider blocks, and isolated points on coarser levels of the same grid (in Z-order
//! a coarse cell is a run of fine cells, so those levels cost only a small table each). Within a cell,
//! the previous query's k-th distance plus the step between the two points bounds the current
//! one, which skips most candidates. Several times faster than one kd-tree query per point;
//! costs 16 bytes a point (sorted copy and index) plus the cell table.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use rayon::prelude::*;

/// Bits per axis of the Z-order code (63 bits in all).
const MORTON_BITS: u32 = 21;

/// The chosen level is the finest whose occupied cells hold at least this many points on
/// average: then a 3×3×3 block on a surface usually holds the 17 nearest.
const MIN_POINTS_PER_CELL: f64 = 8.0;

/// Widest block (in cells from the centre) tried for queries the 3×3×3 block left unsure.
pub(crate) const MAX_RING: u32 = 4;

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

/// Spreads the low 21 bits of `v` so that there are two zero bits between each.
fn spread_bits(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

fn morton(c: [u32; 3]) -> u64 {
    spread_bits(u64::from(c[0]))
        | spread_bits(u64::from(c[1])) << 1
        | spread_bits(u64::from(c[2])) << 2
}

impl Grid {
    pub(crate) fn new(positions: &[[f32; 3]]) -> Self {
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
        let level = choose_level(&keyed, positions.len());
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

    /// Gathers the points of all cells within `ring` cells of `c` into the buffers.
    fn gather(&self, view: LevelView, c: [u32; 3], ring: u32, buffers: &mut QueryBuffers) {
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
    /// neighbours' indices, nearest first, when exact; `emit_unsure(i)` otherwise.
    pub(crate) fn query_cell(
        &self,
        cell: usize,
        k: usize,
        buffers: &mut QueryBuffers,
        mut emit: impl FnMut(u32, &[u32]),
        mut emit_unsure: impl FnMut(u32),
    ) {
        let c = self.cell_coords[cell];
        self.gather(self.fine_view(), c, 1, buffers);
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
                    emit_unsure(self.index[j]);
                }
            }
        }
    }

    /// Answers one query over blocks widened ring by ring up to [`MAX_RING`] on the chosen
    /// level; `None` if even the widest block cannot prove its answer.
    pub(crate) fn query_point<'b>(
        &self,
        q: [f32; 3],
        k: usize,
        buffers: &'b mut QueryBuffers,
    ) -> Option<&'b [u32]> {
        (2..=MAX_RING).find_map(|ring| {
            self.query_in(self.fine_view(), q, ring, k, buffers)
                .then_some(())
        })?;
        Some(&buffers.found)
    }

    /// Answers one query on coarser and coarser levels (each `levels` apart would hold the
    /// previous block); always succeeds, at worst on level 0, which holds the whole cloud.
    pub(crate) fn query_isolated<'b>(
        &self,
        q: [f32; 3],
        k: usize,
        coarse: &[CoarseLevel],
        buffers: &'b mut QueryBuffers,
    ) -> &'b [u32] {
        for level in coarse {
            let view = LevelView {
                fine: None,
                coarse: Some(level),
                cell_size: level.cell_size,
                cells_per_axis: level.cells_per_axis,
            };
            if self.query_in(view, q, 2, k, buffers) {
                break;
            }
        }
        &buffers.found
    }

    /// One query over the block `ring` cells around `q`'s cell of `view`; true when exact.
    fn query_in(
        &self,
        view: LevelView,
        q: [f32; 3],
        ring: u32,
        k: usize,
        buffers: &mut QueryBuffers,
    ) -> bool {
        let c = [0, 1, 2].map(|a| {
            (((q[a] - self.origin[a]) / view.cell_size).max(0.0) as u32)
                .min(view.cells_per_axis - 1)
        });
        self.gather(view, c, ring, buffers);
        let safe = self.safe_radius(view, c, ring, q);
        self.select(q, k, f32::INFINITY, safe, buffers).is_some()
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

/// Finest level whose occupied cells average at least [`MIN_POINTS_PER_CELL`] points, from
/// the sorted codes: two neighbours in Z-order share a cell at level L exactly when their
/// codes agree in the top 3L bits.
fn choose_level(keyed: &[(u64, u32)], n: usize) -> u32 {
    // first_split[b]: adjacent pairs whose highest differing bit is b.
    let mut first_split = [0usize; 64];
    for pair in keyed.windows(2) {
        let x = pair[0].0 ^ pair[1].0;
        if x != 0 {
            first_split[63 - x.leading_zeros() as usize] += 1;
        }
    }
    let mut level = 0;
    for l in 1..=MORTON_BITS {
        // Cells at level l: 1 + pairs differing in the top 3l bits (bits >= 63 - 3l).
        let low_bit = (3 * (MORTON_BITS - l)) as usize;
        let occupied = 1 + first_split[low_bit..].iter().sum::<usize>();
        if (n as f64) / (occupied as f64) < MIN_POINTS_PER_CELL {
            break;
        }
        level = l;
    }
    level
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force k nearest (self included), as distances, for comparison.
    fn brute(points: &[[f32; 3]], q: [f32; 3], k: usize) -> Vec<f32> {
        let mut d: Vec<f32> = points
            .iter()
            .map(|p| (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>())
            .collect();
        d.sort_by(f32::total_cmp);
        d.truncate(k);
        d
    }

    #[test]
    fn grid_answers_match_brute_force() {
        // A wavy sheet plus a few far outliers, to exercise unsure and ring queries.
        let mut points: Vec<[f32; 3]> = (0..4000)
            .map(|i| {
                let (u, v) = ((i % 80) as f32 * 0.1, (i / 80) as f32 * 0.13);
                [
                    u,
                    v,
                    (u * 1.3).sin() * 0.4 + ((i * 7919) % 13) as f32 * 1e-3,
                ]
            })
            .collect();
        points.extend([[30.0, 30.0, 5.0], [-20.0, 4.0, 0.0], [4.0, -25.0, 9.0]]);
        let grid = Grid::new(&points);
        let k = 17;
        let mut buffers = QueryBuffers::default();
        let mut answered = vec![None; points.len()];
        let mut unsure = Vec::new();
        for cell in 0..grid.cell_count() {
            grid.query_cell(
                cell,
                k,
                &mut buffers,
                |i, found| answered[i as usize] = Some(found.to_vec()),
                |i| unsure.push(i),
            );
        }
        let coarse = grid.coarse_levels();
        let mut isolated = 0;
        for &i in &unsure {
            let q = points[i as usize];
            answered[i as usize] = Some(match grid.query_point(q, k, &mut buffers) {
                Some(found) => found.to_vec(),
                None => {
                    isolated += 1;
                    grid.query_isolated(q, k, &coarse, &mut buffers).to_vec()
                }
            });
        }
        assert!(isolated >= 3, "the outliers need the coarse levels");
        for (i, found) in answered.iter().enumerate() {
            let found = found.as_ref().expect("every point answered");
            let q = points[i];
            let got: Vec<f32> = found
                .iter()
                .map(|&j| (0..3).map(|a| (points[j as usize][a] - q[a]).powi(2)).sum())
                .collect();
            assert_eq!(got, brute(&points, q, k), "point {i}");
        }
    }
}
