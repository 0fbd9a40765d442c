//! A static k-d tree over a few thousand k-means centres in 2 or 3 dimensions: exact nearest
//! centre in O(log k) for the classification of §4.2.1. Written here because it needs no
//! insertion, must tolerate duplicate points, and is forty lines.

/// Ranges this small are scanned linearly.
const BUCKET: usize = 8;

#[derive(Clone, Copy, Debug)]
enum Node {
    Leaf {
        lo: u32,
        hi: u32,
    },
    Split {
        axis: u8,
        value: f32,
        left: u32,
        right: u32,
    },
}

/// Nearest-neighbour index over `points`; results are indices into the slice it was built from.
#[derive(Clone, Debug)]
pub struct KdTree<const D: usize> {
    points: Vec<[f32; D]>,
    ids: Vec<u32>,
    nodes: Vec<Node>,
}

impl<const D: usize> KdTree<D> {
    pub fn new(points: &[[f32; D]]) -> Self {
        let mut tree = KdTree {
            points: points.to_vec(),
            ids: (0..points.len() as u32).collect(),
            nodes: Vec::with_capacity(2 * points.len() / BUCKET + 1),
        };
        tree.build(0, points.len());
        tree
    }

    fn build(&mut self, lo: usize, hi: usize) -> u32 {
        let me = self.nodes.len() as u32;
        if hi - lo <= BUCKET {
            self.nodes.push(Node::Leaf {
                lo: lo as u32,
                hi: hi as u32,
            });
            return me;
        }
        let spread = |axis: usize| {
            let values = self.points[lo..hi].iter().map(|p| p[axis]);
            values.clone().fold(f32::NEG_INFINITY, f32::max) - values.fold(f32::INFINITY, f32::min)
        };
        let axis = (0..D)
            .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
            .unwrap_or(0);
        let mid = (lo + hi) / 2;
        // Sort points and ids together through a permutation of the range.
        let mut order: Vec<usize> = (lo..hi).collect();
        order.select_nth_unstable_by(mid - lo, |&a, &b| {
            self.points[a][axis].total_cmp(&self.points[b][axis])
        });
        let points: Vec<[f32; D]> = order.iter().map(|&i| self.points[i]).collect();
        let ids: Vec<u32> = order.iter().map(|&i| self.ids[i]).collect();
        self.points[lo..hi].copy_from_slice(&points);
        self.ids[lo..hi].copy_from_slice(&ids);
        let value = self.points[mid][axis];
        self.nodes.push(Node::Leaf { lo: 0, hi: 0 });
        let left = self.build(lo, mid);
        let right = self.build(mid, hi);
        self.nodes[me as usize] = Node::Split {
            axis: axis as u8,
            value,
            left,
            right,
        };
        me
    }

    /// Index and squared distance of the point nearest to `query`; `None` for an empty tree.
    pub fn nearest(&self, query: &[f32; D]) -> Option<(u32, f32)> {
        if self.points.is_empty() {
            return None;
        }
        let mut best = (u32::MAX, f32::INFINITY);
        self.search(0, query, &mut best);
        (best.0 != u32::MAX).then_some(best)
    }

    fn search(&self, node: u32, query: &[f32; D], best: &mut (u32, f32)) {
        match self.nodes[node as usize] {
            Node::Leaf { lo, hi } => {
                for i in lo as usize..hi as usize {
                    let p = &self.points[i];
                    let d2: f32 = (0..D).map(|k| (p[k] - query[k]) * (p[k] - query[k])).sum();
                    if d2 < best.1 || (d2 == best.1 && self.ids[i] < best.0) {
                        *best = (self.ids[i], d2);
                    }
                }
            }
            Node::Split {
                axis,
                value,
                left,
                right,
            } => {
                let diff = query[axis as usize] - value;
                let (near, far) = if diff < 0.0 {
                    (left, right)
                } else {
                    (right, left)
                };
                self.search(near, query, best);
                if diff * diff <= best.1 {
                    self.search(far, query, best);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut points: Vec<[f32; 3]> = (0..500).map(|_| [next(), next(), next()]).collect();
        points.extend([[0.5, 0.5, 0.5]; 20]);
        let tree = KdTree::new(&points);
        for _ in 0..200 {
            let q = [next(), next(), next()];
            let (id, d2) = tree.nearest(&q).unwrap();
            let brute = points
                .iter()
                .map(|p| (0..3).map(|k| (p[k] - q[k]) * (p[k] - q[k])).sum::<f32>())
                .fold(f32::INFINITY, f32::min);
            assert_eq!(d2, brute);
            let p = points[id as usize];
            assert_eq!(
                (0..3).map(|k| (p[k] - q[k]) * (p[k] - q[k])).sum::<f32>(),
                d2
            );
        }
        assert!(KdTree::<2>::new(&[]).nearest(&[0.0, 0.0]).is_none());
    }
}
