//! Greedy simplification of §3.1.3 (Fig 3.2). A max-heap on the redundancy factor R(p)
//! (eq. 3.2) pops the most redundant DP; if its neighbours enclose it (Fig 3.3) it is pruned,
//! its neighbours forget it (R updated) and those of them that overlap (Fig 3.4) become
//! neighbours of each other (eq. 3.1); otherwise it is kept. Each DP is popped once.
//!
//! Rectangles are scaled down by `shrink` (15 % in the thesis) for every test here; the full
//! rectangles are kept for rendering. The heap holds each pending DP once with an updatable key
//! ([`super::indexed_heap`]); popped DPs (kept or pruned) leave it for good.
//! Neighbours are only ever DPs of the same patch (the candidates never cross patches, and
//! eq. 3.1 only joins neighbours of a neighbour).

use cas_protocol::dp::DpNode;

use super::geometry::{TangentRect, enclosed, normal_agreement, overlaps};
use super::indexed_heap::IndexedHeap;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    Pending,
    Kept,
    Pruned,
}

/// Per-DP redundancy bookkeeping: R(p) = sum / |N(p)|.
struct Redundancy {
    neighbours: Vec<Vec<u32>>,
    sum: Vec<f64>,
}

impl Redundancy {
    fn value(&self, p: usize) -> f64 {
        let count = self.neighbours[p].len();
        if count == 0 {
            0.0
        } else {
            self.sum[p] / count as f64
        }
    }
}

/// Returns the indices of the DPs kept, ascending. `candidates[p]` are p's initial neighbour
/// candidates (symmetric); they become neighbours where their rectangles overlap.
pub fn simplify(nodes: &[DpNode], candidates: &[Vec<u32>], shrink: f32) -> Vec<u32> {
    let scale = f64::from(1.0 - shrink);
    let rects: Vec<TangentRect> = nodes.iter().map(|n| TangentRect::new(n, scale)).collect();
    let mut red = Redundancy {
        neighbours: candidates
            .iter()
            .enumerate()
            .map(|(p, cands)| {
                cands
                    .iter()
                    .copied()
                    .filter(|&q| overlaps(&rects[p], &rects[q as usize]))
                    .collect()
            })
            .collect(),
        sum: vec![0.0; nodes.len()],
    };
    for p in 0..nodes.len() {
        red.sum[p] = red.neighbours[p]
            .iter()
            .map(|&q| normal_agreement(&nodes[p], &nodes[q as usize]))
            .sum();
    }
    let mut heap = IndexedHeap::from_keys((0..nodes.len()).map(|p| red.value(p)).collect());
    let mut state = vec![State::Pending; nodes.len()];
    let mut mark = vec![0u32; nodes.len()];
    let mut stamp = 0u32;
    while let Some(p) = heap.pop() {
        let p = p as usize;
        let around = std::mem::take(&mut red.neighbours[p]);
        if !enclosed(&rects[p], around.iter().map(|&q| rects[q as usize])) {
            state[p] = State::Kept;
            red.neighbours[p] = around;
            continue;
        }
        state[p] = State::Pruned;
        for &q in &around {
            let q = q as usize;
            red.neighbours[q].retain(|&x| x as usize != p);
            red.sum[q] -= normal_agreement(&nodes[p], &nodes[q]);
        }
        // Eq. 3.1: p's neighbours that overlap each other become neighbours. `mark` stamps
        // N(q1) so the membership test is O(1).
        for (i, &q1) in around.iter().enumerate() {
            let a = q1 as usize;
            stamp += 1;
            for &x in &red.neighbours[a] {
                mark[x as usize] = stamp;
            }
            for &q2 in &around[i + 1..] {
                let b = q2 as usize;
                if mark[b] == stamp || !overlaps(&rects[a], &rects[b]) {
                    continue;
                }
                let agreement = normal_agreement(&nodes[a], &nodes[b]);
                red.neighbours[a].push(q2);
                red.neighbours[b].push(q1);
                red.sum[a] += agreement;
                red.sum[b] += agreement;
            }
        }
        // One heap update per ex-neighbour, after all its changes.
        for &q in &around {
            heap.update(q, red.value(q as usize));
        }
    }
    (0..nodes.len() as u32)
        .filter(|&p| state[p as usize] == State::Kept)
        .collect()
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    #[test]
    fn dense_flat_grid_simplifies_without_losing_coverage() {
        // A 20×20 grid of flat DPs at spacing 0.1 with half extents 0.3: heavily oversampled.
        let n = 20usize;
        let nodes: Vec<DpNode> = (0..n * n)
            .map(|k| DpNode {
                position: Vec3::new((k / n) as f32 * 0.1, (k % n) as f32 * 0.1, 0.0),
                dir_u: Vec3::X,
                dir_v: Vec3::Y,
                lambda_u: 0.0,
                lambda_v: 0.0,
                half_extent: [0.3, 0.3],
            })
            .collect();
        let candidates: Vec<Vec<u32>> = (0..n * n)
            .map(|k| {
                let (i, j) = ((k / n) as i64, (k % n) as i64);
                let mut ring = Vec::new();
                for di in -2..=2i64 {
                    for dj in -2..=2i64 {
                        let (a, b) = (i + di, j + dj);
                        if (di, dj) != (0, 0)
                            && (0..n as i64).contains(&a)
                            && (0..n as i64).contains(&b)
                        {
                            ring.push((a * n as i64 + b) as u32);
                        }
                    }
                }
                ring
            })
            .collect();
        let kept = simplify(&nodes, &candidates, 0.15);
        assert!(
            kept.len() < nodes.len() / 3,
            "kept {} of {}",
            kept.len(),
            nodes.len()
        );
        // Every grid point (the sampled surface) is still inside some kept rectangle.
        for node in &nodes {
            let covered = kept.iter().any(|&k| {
                let d = node.position - nodes[k as usize].position;
                d.x.abs() <= 0.3 && d.y.abs() <= 0.3
            });
            assert!(covered, "{:?} uncovered", node.position);
        }
    }
}
