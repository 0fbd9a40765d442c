//! k-nearest-neighbour PCA normals and the neighbour graph used to orient them. One kd-tree
//! query per point (in parallel with rayon) serves both: the `k` nearest give the covariance
//! whose smallest eigenvector is the normal (unoriented), and the nearest [`GRAPH_K`] of them,
//! kept as a fixed-width row, are the edges along which orientation is propagated. Queries go
//! through the exact grid search of [`super::grid`].

use rayon::prelude::*;

use super::eigen::{SymMat3, smallest_eigenvector};
use super::grid::{Grid, QueryBuffers};

/// Neighbours kept per point for orientation: enough to connect the surface, few enough to
/// cost 32 bytes a point.
pub(crate) const GRAPH_K: usize = 8;

/// Marks an unused slot in a graph row (clouds with fewer than `GRAPH_K + 1` points).
pub(crate) const NO_NEIGHBOUR: u32 = u32::MAX;

/// Neighbour rows, one per point, nearest first.
pub(crate) type Graph = Vec<[u32; GRAPH_K]>;

/// Grid cells answered per parallel batch before their results are written back.
const CELLS_PER_BATCH: usize = 1 << 14;

/// Direction given to points whose neighbourhood has no defined normal (all coincident).
const FALLBACK_NORMAL: [f32; 3] = [0.0, 0.0, 1.0];

/// One answered query: the point, its graph row, and its PCA normal when it needed one.
type Answer = (u32, [u32; GRAPH_K], Option<[f32; 3]>);

/// Builds the neighbour graph for every point and writes a PCA normal into every point whose
/// normal is zero. Returns the graph, how many normals were estimated, and how many points
/// were isolated enough to need the coarse-level search.
pub(crate) fn estimate(
    positions: &[[f32; 3]],
    normals: &mut [[f32; 3]],
    k: usize,
) -> (Graph, usize, usize) {
    let k = k.max(3);
    // One more than needed, since each point finds itself.
    let query_k = (k.max(GRAPH_K) + 1).min(positions.len()).max(1);
    let answer = |i: u32, nearest: &[u32], normals: &[[f32; 3]]| -> Answer {
        let mut row = [NO_NEIGHBOUR; GRAPH_K];
        for (slot, &j) in row.iter_mut().zip(nearest.iter().filter(|&&j| j != i)) {
            *slot = j;
        }
        let normal = (normals[i as usize] == [0.0; 3]).then(|| {
            let used = nearest.len().min(k + 1);
            pca_normal(
                positions,
                positions[i as usize],
                nearest[..used].iter().copied(),
            )
        });
        (i, row, normal)
    };
    // The grid is built before the graph is allocated, to keep the peak memory down.
    let grid = Grid::new(positions);
    let mut graph: Graph = vec![[NO_NEIGHBOUR; GRAPH_K]; positions.len()];
    let mut estimated = 0;
    let mut unsure: Vec<u32> = Vec::new();
    let mut cell = 0;
    while cell < grid.cell_count() {
        let batch = cell..(cell + CELLS_PER_BATCH).min(grid.cell_count());
        cell = batch.end;
        let normals_read: &[[f32; 3]] = normals;
        let results: Vec<(Vec<Answer>, Vec<u32>)> = batch
            .into_par_iter()
            .map_init(QueryBuffers::default, |buffers, cell| {
                let mut answers = Vec::new();
                let mut cell_unsure = Vec::new();
                grid.query_cell(
                    cell,
                    query_k,
                    buffers,
                    |i, found| answers.push(answer(i, found, normals_read)),
                    |i| cell_unsure.push(i),
                );
                (answers, cell_unsure)
            })
            .collect();
        for (answers, cell_unsure) in results {
            estimated += store(&answers, &mut graph, normals);
            unsure.extend(cell_unsure);
        }
    }
    // Wider blocks for the queries the 3×3×3 block could not settle.
    let normals_read: &[[f32; 3]] = normals;
    let (answers, left): (Vec<Option<Answer>>, Vec<Option<u32>>) = unsure
        .par_iter()
        .map_init(QueryBuffers::default, |buffers, &i| {
            match grid.query_point(positions[i as usize], query_k, buffers) {
                Some(found) => (Some(answer(i, found, normals_read)), None),
                None => (None, Some(i)),
            }
        })
        .unzip();
    let answers: Vec<Answer> = answers.into_iter().flatten().collect();
    estimated += store(&answers, &mut graph, normals);
    let left: Vec<u32> = left.into_iter().flatten().collect();
    if !left.is_empty() {
        // Isolated points far from everything: answered on coarser levels of the same grid.
        let coarse = grid.coarse_levels();
        let normals_read: &[[f32; 3]] = normals;
        let answers: Vec<Answer> = left
            .par_iter()
            .map_init(QueryBuffers::default, |buffers, &i| {
                let found = grid.query_isolated(positions[i as usize], query_k, &coarse, buffers);
                answer(i, found, normals_read)
            })
            .collect();
        estimated += store(&answers, &mut graph, normals);
    }
    tracing::debug!(
        points = positions.len(),
        unsure = unsure.len(),
        isolated = left.len(),
        "kNN graph built"
    );
    (graph, estimated, left.len())
}

/// Writes answers into the graph and normals; returns how many normals were estimated.
fn store(answers: &[Answer], graph: &mut Graph, normals: &mut [[f32; 3]]) -> usize {
    let mut estimated = 0;
    for (i, row, normal) in answers {
        graph[*i as usize] = *row;
        if let Some(normal) = normal {
            normals[*i as usize] = *normal;
            estimated += 1;
        }
    }
    estimated
}

/// Normal of the neighbourhood: smallest principal axis of the neighbours' covariance.
fn pca_normal(
    positions: &[[f32; 3]],
    query: [f32; 3],
    neighbours: impl Iterator<Item = u32>,
) -> [f32; 3] {
    // Covariance about the query point in f64: differences are small, sums are not.
    let mut sum = [0.0f64; 3];
    let mut outer: SymMat3 = [0.0; 6];
    let mut m = 0usize;
    for item in neighbours {
        let p = positions[item as usize];
        let d = [0, 1, 2].map(|a| f64::from(p[a] - query[a]));
        sum = [sum[0] + d[0], sum[1] + d[1], sum[2] + d[2]];
        outer = [
            outer[0] + d[0] * d[0],
            outer[1] + d[0] * d[1],
            outer[2] + d[0] * d[2],
            outer[3] + d[1] * d[1],
            outer[4] + d[1] * d[2],
            outer[5] + d[2] * d[2],
        ];
        m += 1;
    }
    let m = m.max(1) as f64;
    let mean = sum.map(|s| s / m);
    let cov: SymMat3 = [
        outer[0] / m - mean[0] * mean[0],
        outer[1] / m - mean[0] * mean[1],
        outer[2] / m - mean[0] * mean[2],
        outer[3] / m - mean[1] * mean[1],
        outer[4] / m - mean[1] * mean[2],
        outer[5] / m - mean[2] * mean[2],
    ];
    smallest_eigenvector(&cov)
        .map(|v| v.map(|c| c as f32))
        .unwrap_or(FALLBACK_NORMAL)
}
