//! k-nearest-neighbour PCA normals and the neighbour graph used to orient them. One
//! neighbour query per point (in parallel with rayon) serves both: the `k` nearest give the
//! covariance whose smallest eigenvector is the normal (unoriented), and the nearest
//! [`GRAPH_K`] of them, kept as a fixed-width row, are the edges along which orientation is
//! propagated. Queries go through the exact grid search of [`super::grid`]; the few it leaves
//! (points far from everything) are answered by scanning the cloud, and when there are many
//! (clusters far denser than the rest, where a uniform grid would turn quadratic) by a kiddo
//! kd-tree, built only then since it costs 24 bytes a point while it is built.

use std::collections::BinaryHeap;
use std::num::NonZero;

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;

use super::eigen::{SymMat3, smallest_eigenvector};
use super::grid::{Grid, QueryBuffers, Unsure};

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

/// Most point-to-point distances the leftover queries may cost as whole-cloud scans before a
/// kd-tree is built instead (the tree costs 24 bytes a point while it is built).
const BRUTE_FORCE_BUDGET: usize = 1 << 31;

/// A cell's answered queries and the points it could not settle (with the reason).
type CellOutcome = (Vec<Answer>, Vec<(u32, Unsure)>);

/// How many queries needed the slower paths.
pub(crate) struct KnnCounts {
    /// Answered on coarser grid levels.
    pub isolated: usize,
    /// Left by the grid (too far from everything, or inside clusters too dense for it):
    /// answered by whole-cloud scans, or by a kd-tree when there are many.
    pub leftover_queries: usize,
}

/// One answered query: the point, its graph row, and its PCA normal when it needed one.
type Answer = (u32, [u32; GRAPH_K], Option<[f32; 3]>);

/// Builds the neighbour graph for every point and writes a PCA normal into every point whose
/// normal is zero. Returns the graph, how many normals were estimated, and how many points
/// were isolated enough to need the coarse-level search.
pub(crate) fn estimate(
    positions: &[[f32; 3]],
    normals: &mut [[f32; 3]],
    k: usize,
) -> (Graph, usize, KnnCounts) {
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
    let grid = Grid::new(positions, query_k);
    let mut graph: Graph = vec![[NO_NEIGHBOUR; GRAPH_K]; positions.len()];
    let mut estimated = 0;
    let mut unsure: Vec<u32> = Vec::new();
    // Queries the grid cannot answer cheaply (dense clusters): a kd-tree takes them at the end.
    let mut dense: Vec<u32> = Vec::new();
    let mut cell = 0;
    while cell < grid.cell_count() {
        let batch = cell..(cell + CELLS_PER_BATCH).min(grid.cell_count());
        cell = batch.end;
        let normals_read: &[[f32; 3]] = normals;
        let results: Vec<CellOutcome> = batch
            .into_par_iter()
            .map_init(QueryBuffers::default, |buffers, cell| {
                let mut answers = Vec::new();
                let mut cell_unsure = Vec::new();
                grid.query_cell(
                    cell,
                    query_k,
                    buffers,
                    |i, found| answers.push(answer(i, found, normals_read)),
                    |i, why| cell_unsure.push((i, why)),
                );
                (answers, cell_unsure)
            })
            .collect();
        for (answers, cell_unsure) in results {
            estimated += store(&answers, &mut graph, normals);
            for (i, why) in cell_unsure {
                match why {
                    Unsure::Wider => unsure.push(i),
                    Unsure::Dense => dense.push(i),
                }
            }
        }
    }
    let mut answers = Vec::new();
    grid.excess_neighbours(query_k - 1, |i, found| {
        answers.push(answer(i, found, normals))
    });
    estimated += store(&answers, &mut graph, normals);
    // Wider blocks for the queries the 3×3×3 block could not settle.
    let (answers, isolated) = answer_each(&unsure, &mut dense, |i, buffers| {
        grid.query_point(positions[i as usize], query_k, buffers)
            .map(|found| answer(i, found, normals))
    });
    estimated += store(&answers, &mut graph, normals);
    if !isolated.is_empty() {
        // Isolated points far from everything: coarser levels of the same grid.
        let coarse = grid.coarse_levels();
        let (answers, _) = answer_each(&isolated, &mut dense, |i, buffers| {
            grid.query_isolated(positions[i as usize], query_k, &coarse, buffers)
                .map(|found| answer(i, found, normals))
        });
        estimated += store(&answers, &mut graph, normals);
    }
    drop(grid);
    let brute_force = dense.len().saturating_mul(positions.len()) <= BRUTE_FORCE_BUDGET;
    if !dense.is_empty() && brute_force {
        // A few queries: a scan of the whole cloud each is cheaper than building a tree.
        let answers: Vec<Answer> = dense
            .par_iter()
            .map(|&i| {
                answer(
                    i,
                    &scan_nearest(positions, positions[i as usize], query_k),
                    normals,
                )
            })
            .collect();
        estimated += store(&answers, &mut graph, normals);
    } else if !dense.is_empty() {
        let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(positions);
        let nk = NonZero::new(query_k).unwrap_or(NonZero::<usize>::MIN);
        let answers: Vec<Answer> = dense
            .par_iter()
            .map(|&i| {
                let found = tree.nearest_n::<SquaredEuclidean>(&positions[i as usize], nk);
                let nearest: Vec<u32> = found.iter().map(|n| n.item).collect();
                answer(i, &nearest, normals)
            })
            .collect();
        estimated += store(&answers, &mut graph, normals);
    }
    tracing::debug!(
        points = positions.len(),
        unsure = unsure.len(),
        isolated = isolated.len(),
        dense = dense.len(),
        "kNN graph built"
    );
    (
        graph,
        estimated,
        KnnCounts {
            isolated: isolated.len(),
            leftover_queries: dense.len(),
        },
    )
}

/// Runs `query` on each point in parallel: answers, the points still unsettled, and (pushed
/// onto `dense`) those whose blocks were too full.
fn answer_each(
    points: &[u32],
    dense: &mut Vec<u32>,
    query: impl Fn(u32, &mut QueryBuffers) -> Result<Answer, Unsure> + Sync,
) -> (Vec<Answer>, Vec<u32>) {
    let outcomes: Vec<(u32, Result<Answer, Unsure>)> = points
        .par_iter()
        .map_init(QueryBuffers::default, |buffers, &i| (i, query(i, buffers)))
        .collect();
    let mut answers = Vec::with_capacity(outcomes.len());
    let mut unsettled = Vec::new();
    for (i, outcome) in outcomes {
        match outcome {
            Ok(answer) => answers.push(answer),
            Err(Unsure::Wider) => unsettled.push(i),
            Err(Unsure::Dense) => dense.push(i),
        }
    }
    (answers, unsettled)
}

/// The `k` nearest of `q` by a scan of every point, nearest first (ties by index).
fn scan_nearest(positions: &[[f32; 3]], q: [f32; 3], k: usize) -> Vec<u32> {
    // Max-heap of the best k so far; squared distances of finite points order like their
    // bit patterns, so they are kept as u32.
    let mut best: BinaryHeap<(u32, u32)> = BinaryHeap::with_capacity(k + 1);
    for (j, p) in positions.iter().enumerate() {
        let d = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
        let entry = (d.to_bits(), j as u32);
        if best.len() < k {
            best.push(entry);
        } else if best.peek().is_some_and(|&top| entry < top) {
            best.pop();
            best.push(entry);
        }
    }
    best.into_sorted_vec().into_iter().map(|(_, j)| j).collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_normals_and_a_pile_of_duplicates() {
        // A tilted plane z = 0.5 x, plus 200k copies of one point (missing samples written
        // as zeros, as some organised scans do): the pile must not make the search quadratic.
        let mut positions: Vec<[f32; 3]> = (0..10_000)
            .map(|i| {
                let (x, y) = ((i % 100) as f32 * 0.01, (i / 100) as f32 * 0.01);
                [x, y, 0.5 * x]
            })
            .collect();
        positions.extend(std::iter::repeat_n([5.0, 5.0, 5.0], 200_000));
        let mut normals = vec![[0.0; 3]; positions.len()];
        let (graph, estimated, _) = estimate(&positions, &mut normals, 16);
        assert_eq!(estimated, positions.len());
        let expected = [-0.5 / 1.25f32.sqrt(), 0.0, 1.0 / 1.25f32.sqrt()];
        for n in &normals[..10_000] {
            let d = n[0] * expected[0] + n[1] * expected[1] + n[2] * expected[2];
            assert!(d.abs() > 0.999, "normal {n:?}");
        }
        // Duplicates find duplicates.
        for row in &graph[10_000..] {
            assert!(
                row.iter().all(|&j| j >= 10_000 && j != NO_NEIGHBOUR),
                "{row:?}"
            );
        }
    }

    #[test]
    fn dense_cluster_in_a_sparse_cloud_matches_brute_force() {
        // 60k points in a 1 cm cube beside 20k points spread over 100 m: at the grid's level
        // the cube is one cell, too full to search, so its queries take the kd-tree.
        let mut positions: Vec<[f32; 3]> = (0..20_000)
            .map(|i| {
                let (x, y) = ((i % 200) as f32 * 0.5, (i / 200) as f32 * 0.5);
                [x, y, (x * 0.05).sin()]
            })
            .collect();
        let mut seed = 12345u64;
        let mut unit = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        positions.extend(
            (0..60_000).map(|_| [50.0 + 0.01 * unit(), 25.0 + 0.01 * unit(), 0.01 * unit()]),
        );
        let mut normals = vec![[0.0; 3]; positions.len()];
        let (graph, _, counts) = estimate(&positions, &mut normals, 16);
        assert!(
            counts.leftover_queries >= 60_000,
            "{} tree queries",
            counts.leftover_queries
        );
        let d2 = |a: [f32; 3], b: [f32; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>();
        for i in (0..positions.len()).step_by(997) {
            let mut brute: Vec<f32> = (0..positions.len())
                .filter(|&j| j != i)
                .map(|j| d2(positions[i], positions[j]))
                .collect();
            brute.sort_by(f32::total_cmp);
            let got: Vec<f32> = graph[i]
                .iter()
                .map(|&j| d2(positions[i], positions[j as usize]))
                .collect();
            assert_eq!(got, brute[..GRAPH_K], "point {i}");
        }
    }

    #[test]
    fn scan_nearest_is_sorted_and_exact() {
        let positions: Vec<[f32; 3]> = (0..500)
            .map(|i| [(i * 37 % 101) as f32, (i % 7) as f32, 0.0])
            .collect();
        let q = [50.2, 3.1, 0.4];
        let found = scan_nearest(&positions, q, 10);
        let d2 = |j: u32| {
            (0..3)
                .map(|a| (positions[j as usize][a] - q[a]).powi(2))
                .sum::<f32>()
        };
        let mut all: Vec<f32> = (0..500).map(d2).collect();
        all.sort_by(f32::total_cmp);
        assert_eq!(found.iter().map(|&j| d2(j)).collect::<Vec<_>>(), all[..10]);
    }
}
