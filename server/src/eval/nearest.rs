//! Nearest-neighbour matching for the quality measures: a kd-tree (kiddo) over a point set, with
//! a brute-force path for the small sets of a leaf, where building a tree costs more than the
//! search it saves.

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;

/// Sets up to this size are searched exhaustively (a leaf holds 6–30 points).
const BRUTE_FORCE_MAX: usize = 48;
/// Queries per rayon task when one node's search is itself parallel.
const QUERY_CHUNK: usize = 4096;

type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// A searchable point set.
pub struct PointIndex<'a> {
    points: &'a [[f32; 3]],
    tree: Option<Tree>,
}

impl std::fmt::Debug for PointIndex<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex")
            .field("points", &self.points.len())
            .finish()
    }
}

pub fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

impl<'a> PointIndex<'a> {
    /// Indexes `points` (which must not be empty for [`Self::nearest`] to find anything).
    pub fn new(points: &'a [[f32; 3]]) -> Self {
        let tree = (points.len() > BRUTE_FORCE_MAX).then(|| Tree::new_from_slice(points));
        Self { points, tree }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Index of the nearest point and its squared distance; `None` for an empty set.
    pub fn nearest(&self, query: &[f32; 3]) -> Option<(usize, f32)> {
        match &self.tree {
            Some(tree) => {
                let hit = tree.nearest_one::<SquaredEuclidean>(query);
                Some((hit.item as usize, hit.distance))
            }
            None => self
                .points
                .iter()
                .enumerate()
                .map(|(i, p)| (i, dist2(p, query)))
                .min_by(|a, b| a.1.total_cmp(&b.1)),
        }
    }

    /// Sum over `queries` of the squared distance to the nearest point, in f64. Parallel when
    /// the query set is large (one node near the root can hold millions of points).
    pub fn sum_nearest_dist2(&self, queries: &[[f32; 3]]) -> f64 {
        let one = |q: &[f32; 3]| self.nearest(q).map_or(0.0, |(_, d)| f64::from(d));
        if queries.len() > QUERY_CHUNK {
            queries
                .par_chunks(QUERY_CHUNK)
                .map(|c| c.iter().map(one).sum::<f64>())
                .sum()
        } else {
            queries.iter().map(one).sum()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<[f32; 3]> {
        (0..n * n * n)
            .map(|i| [(i % n) as f32, ((i / n) % n) as f32, (i / (n * n)) as f32])
            .collect()
    }

    #[test]
    fn tree_and_brute_force_agree() {
        let points = grid(6); // 216 points: kd-tree path
        let index = PointIndex::new(&points);
        let small = PointIndex::new(&points[..20]);
        for q in [[0.4f32, 0.4, 0.4], [2.6, 3.1, 4.9], [-1.0, 7.0, 2.5]] {
            let (i, d) = index.nearest(&q).unwrap();
            let brute = points
                .iter()
                .map(|p| dist2(p, &q))
                .min_by(|a, b| a.total_cmp(b))
                .unwrap();
            assert!((d - brute).abs() < 1e-5 && (dist2(&points[i], &q) - brute).abs() < 1e-5);
            let (j, ds) = small.nearest(&q).unwrap();
            assert!(j < 20 && ds >= d);
        }
        let shifted: Vec<[f32; 3]> = points.iter().map(|p| [p[0] + 0.5, p[1], p[2]]).collect();
        // Every shifted point is 0.5 from a grid point.
        let sum = index.sum_nearest_dist2(&shifted);
        assert!((sum - 0.25 * points.len() as f64).abs() < 1e-6, "{sum}");
    }

    #[test]
    fn duplicates_are_fine() {
        let points = vec![[1.0f32, 2.0, 3.0]; 500];
        let index = PointIndex::new(&points);
        assert_eq!(index.nearest(&[1.0, 2.0, 3.0]).map(|h| h.1), Some(0.0));
    }
}
