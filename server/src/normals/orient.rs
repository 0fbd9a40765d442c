//! Consistent orientation of unoriented normals (Hoppe et al. 1992, made cheap): a best-first
//! traversal of the kNN graph where an edge's cost is 1 − |n_i·n_j|, so orientation flows
//! first across flat, smooth regions and last across creases, which is what the minimum
//! spanning tree of those costs achieves. Instead of building the tree, a bucket queue over
//! the quantised cost pops the cheapest frontier edge in O(1); each point's sign is fixed when
//! it is reached. Start points: points whose normal is already known (file, mesh faces), points
//! whose sign a per-input rule decides confidently (up for airborne LIDAR, toward the scanner
//! for range scans), and, for each connected part still unreached, the point farthest from the
//! part's centroid, made to point away from it (there the surface faces outward). Last, two
//! sweeps of neighbour voting flip the points most of whose neighbours disagree: propagation
//! takes each sign from a single neighbour, and noise makes some of those choices wrong.

use std::collections::HashMap;

use super::knn::{Graph, NO_NEIGHBOUR};
use super::{Orientation, Segment};

/// A range scanner sees only surfaces facing it, so a sign toward the scanner is trusted when
/// the normal is within ~73° of that direction; flatter ones (grazing angles) get their sign
/// from neighbours.
const TOWARD_MIN_COS: f32 = 0.3;

/// "Up" is trusted only within 45° of vertical: the PCA normals of walls and steep roofs are
/// too close to horizontal for the sign of their z to mean anything (measured on lone-star:
/// flipped surface pairs 1.1 % when trusting up to 73°, 0.33 % up to 45°).
const UP_MIN_COS: f32 = 0.7;

/// Sweeps of neighbour voting after propagation (each is one pass over the graph; the
/// second still fixes a few, later ones almost none).
const VOTE_SWEEPS: usize = 2;

/// Priority levels of the bucket queue.
const BUCKETS: usize = 64;

/// Counts of how signs were decided.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OrientStats {
    /// Points whose sign a per-input rule decided.
    pub anchored: usize,
    /// Parts seeded by the farthest-from-centroid rule.
    pub seeds: usize,
    /// Points reached along graph edges.
    pub propagated: usize,
    /// Signs flipped afterwards because most of the point's neighbours disagreed.
    pub revoted: usize,
}

/// Frontier edges by quantised cost; each entry is a target point and whether to flip it.
struct BucketQueue {
    buckets: Vec<Vec<u64>>,
    lowest: usize,
}

impl BucketQueue {
    fn new() -> Self {
        Self {
            buckets: (0..BUCKETS).map(|_| Vec::new()).collect(),
            lowest: BUCKETS,
        }
    }

    fn push(&mut self, bucket: usize, target: u32, flip: bool) {
        self.buckets[bucket].push(u64::from(target) | (u64::from(flip) << 32));
        self.lowest = self.lowest.min(bucket);
    }

    fn pop(&mut self) -> Option<(u32, bool)> {
        while self.lowest < BUCKETS {
            if let Some(entry) = self.buckets[self.lowest].pop() {
                return Some((entry as u32, entry >> 32 != 0));
            }
            self.lowest += 1;
        }
        None
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

struct Propagation<'a> {
    normals: &'a mut [[f32; 3]],
    graph: &'a Graph,
    visited: Vec<bool>,
    queue: BucketQueue,
    stats: OrientStats,
}

impl Propagation<'_> {
    /// Pushes the unvisited neighbours of the (visited, final) point `i`.
    fn push_neighbours(&mut self, i: usize) {
        let n_i = self.normals[i];
        for &j in &self.graph[i] {
            if j == NO_NEIGHBOUR || self.visited[j as usize] {
                continue;
            }
            let d = dot(n_i, self.normals[j as usize]);
            // sqrt spreads the small costs (nearly parallel normals) over more buckets.
            let cost = (1.0 - d.abs()).max(0.0).sqrt();
            let bucket = ((cost * BUCKETS as f32) as usize).min(BUCKETS - 1);
            self.queue.push(bucket, j, d < 0.0);
        }
    }

    /// Fixes the sign of `i`, marks it reached and queues its neighbours.
    fn settle(&mut self, i: usize, flip: bool) {
        if flip {
            self.normals[i] = self.normals[i].map(|c| -c);
        }
        self.visited[i] = true;
        self.push_neighbours(i);
    }

    fn run(&mut self) {
        while let Some((j, flip)) = self.queue.pop() {
            if !self.visited[j as usize] {
                self.stats.propagated += 1;
                self.settle(j as usize, flip);
            }
        }
    }

    /// Graph edges point from a point to its kNN, not back; a point that is nobody's neighbour
    /// is reached here by taking the sign of its most parallel reached neighbour.
    fn pull_unreached(&mut self) -> bool {
        let mut progress = false;
        for i in 0..self.visited.len() {
            if self.visited[i] {
                continue;
            }
            let n_i = self.normals[i];
            let best = self.graph[i]
                .iter()
                .filter(|&&j| j != NO_NEIGHBOUR && self.visited[j as usize])
                .map(|&j| dot(n_i, self.normals[j as usize]))
                .max_by(|a, b| a.abs().total_cmp(&b.abs()));
            if let Some(d) = best {
                self.stats.propagated += 1;
                self.settle(i, d < 0.0);
                self.run();
                progress = true;
            }
        }
        progress
    }
}

/// Orients `normals` in place. `fixed` marks normals that are already oriented (kept as they
/// are); the others get their sign from the rules above.
pub(crate) fn orient(
    positions: &[[f32; 3]],
    normals: &mut [[f32; 3]],
    graph: &Graph,
    fixed: &[bool],
    segments: &[Segment],
) -> OrientStats {
    let mut prop = Propagation {
        normals,
        graph,
        visited: fixed.to_vec(),
        queue: BucketQueue::new(),
        stats: OrientStats::default(),
    };
    for segment in segments {
        let (direction, min_cos) = match segment.orientation {
            Orientation::Outward => continue,
            Orientation::Up => ([0.0, 0.0, 1.0], UP_MIN_COS),
            Orientation::Toward(d) => (d, TOWARD_MIN_COS),
        };
        for i in segment.range.clone().filter(|&i| i < fixed.len()) {
            let c = dot(prop.normals[i], direction);
            if !prop.visited[i] && c.abs() >= min_cos {
                if c < 0.0 {
                    prop.normals[i] = prop.normals[i].map(|v| -v);
                }
                prop.visited[i] = true;
                prop.stats.anchored += 1;
            }
        }
    }
    for i in 0..prop.visited.len() {
        if prop.visited[i] {
            prop.push_neighbours(i);
        }
    }
    prop.run();
    loop {
        while prop.pull_unreached() {}
        if prop.visited.iter().all(|&v| v) {
            break;
        }
        seed_unreached_parts(&mut prop, positions);
        prop.run();
    }
    for _ in 0..VOTE_SWEEPS {
        prop.stats.revoted += vote_signs(prop.normals, graph, fixed);
    }
    prop.stats
}

/// Seeds every connected part of the unreached points at its point farthest from the part's
/// centroid, oriented away from the centroid.
fn seed_unreached_parts(prop: &mut Propagation, positions: &[[f32; 3]]) {
    let n = positions.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(parent: &mut [u32], mut i: u32) -> u32 {
        while parent[i as usize] != i {
            let grand = parent[parent[i as usize] as usize];
            parent[i as usize] = grand;
            i = grand;
        }
        i
    }
    for i in (0..n).filter(|&i| !prop.visited[i]) {
        for &j in &prop.graph[i] {
            if j != NO_NEIGHBOUR && !prop.visited[j as usize] {
                let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
                if a != b {
                    parent[a.max(b) as usize] = a.min(b);
                }
            }
        }
    }
    let mut centroids: HashMap<u32, ([f64; 3], usize)> = HashMap::new();
    for i in (0..n).filter(|&i| !prop.visited[i]) {
        let entry = centroids
            .entry(find(&mut parent, i as u32))
            .or_insert(([0.0; 3], 0));
        for (sum, &coord) in entry.0.iter_mut().zip(&positions[i]) {
            *sum += f64::from(coord);
        }
        entry.1 += 1;
    }
    let mut farthest: HashMap<u32, (f64, usize)> = HashMap::new();
    for i in (0..n).filter(|&i| !prop.visited[i]) {
        let root = find(&mut parent, i as u32);
        let Some(&(sum, count)) = centroids.get(&root) else {
            continue;
        };
        let d2: f64 = (0..3)
            .map(|a| (f64::from(positions[i][a]) - sum[a] / count as f64).powi(2))
            .sum();
        let best = farthest.entry(root).or_insert((-1.0, i));
        if d2 > best.0 {
            *best = (d2, i);
        }
    }
    let mut seeds: Vec<(u32, usize)> = farthest
        .into_iter()
        .map(|(root, (_, i))| (root, i))
        .collect();
    seeds.sort_unstable();
    for (root, i) in seeds {
        let Some(&(sum, count)) = centroids.get(&root) else {
            continue;
        };
        let outward: [f32; 3] =
            [0, 1, 2].map(|a| (f64::from(positions[i][a]) - sum[a] / count as f64) as f32);
        prop.stats.seeds += 1;
        let flip = dot(prop.normals[i], outward) < 0.0;
        prop.settle(i, flip);
    }
}

/// One sweep of local voting: a point whose neighbours, weighted by |n_i·n_j|, mostly point
/// the other way is flipped. Propagation decides each sign from a single neighbour; this
/// corrects the decisions that noise made wrong. Returns how many signs changed.
fn vote_signs(normals: &mut [[f32; 3]], graph: &Graph, fixed: &[bool]) -> usize {
    let mut flipped = 0;
    for i in 0..normals.len() {
        if fixed[i] {
            continue;
        }
        let n_i = normals[i];
        let votes: f32 = graph[i]
            .iter()
            .filter(|&&j| j != NO_NEIGHBOUR)
            .map(|&j| dot(n_i, normals[j as usize]))
            .sum();
        if votes < 0.0 {
            normals[i] = n_i.map(|c| -c);
            flipped += 1;
        }
    }
    flipped
}
