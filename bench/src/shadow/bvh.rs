//! A bounding volume hierarchy over a triangle mesh, for exact ray casting: the ground truth
//! the statistical-point shadows are checked against. Median split on the longest axis of the
//! triangle centroids; Möller–Trumbore intersection.

use glam::Vec3;

/// Triangles per leaf at most.
const LEAF_TRIANGLES: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first triangle in `order`; inner: the second child (the first follows the node).
    start_or_right: u32,
    /// Triangles in a leaf; 0 for an inner node.
    count: u32,
}

/// A ray hit: distance along the (unit) direction and the triangle with its barycentrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub triangle: u32,
    /// Weights of the triangle's second and third vertices.
    pub uv: [f32; 2],
}

pub struct MeshBvh {
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    order: Vec<u32>,
}

impl MeshBvh {
    /// Builds over `faces`; faces naming a vertex that does not exist are left out.
    pub fn new(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> Self {
        let positions: Vec<Vec3> = positions.iter().map(|&p| Vec3::from(p)).collect();
        let faces: Vec<[u32; 3]> = faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| (i as usize) < positions.len()))
            .collect();
        let centroids: Vec<Vec3> = faces
            .iter()
            .map(|f| f.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0)
            .collect();
        let mut bvh = Self {
            positions,
            faces,
            nodes: Vec::new(),
            order: (0..centroids.len() as u32).collect(),
        };
        if !bvh.order.is_empty() {
            let n = bvh.order.len();
            bvh.build(&centroids, 0, n);
        }
        bvh
    }

    pub fn triangle(&self, index: u32) -> [Vec3; 3] {
        self.faces[index as usize].map(|i| self.positions[i as usize])
    }

    pub fn face(&self, index: u32) -> [u32; 3] {
        self.faces[index as usize]
    }

    fn build(&mut self, centroids: &[Vec3], start: usize, end: usize) -> usize {
        let (mut min, mut max) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        let (mut cmin, mut cmax) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for &t in &self.order[start..end] {
            for v in self.triangle(t) {
                min = min.min(v);
                max = max.max(v);
            }
            cmin = cmin.min(centroids[t as usize]);
            cmax = cmax.max(centroids[t as usize]);
        }
        let index = self.nodes.len();
        self.nodes.push(Node {
            min,
            max,
            start_or_right: start as u32,
            count: (end - start) as u32,
        });
        let extent = cmax - cmin;
        if end - start <= LEAF_TRIANGLES || extent.max_element() <= 0.0 {
            return index;
        }
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        self.build(centroids, start, mid);
        let right = self.build(centroids, mid, end);
        self.nodes[index].start_or_right = right as u32;
        self.nodes[index].count = 0;
        index
    }

    /// The nearest hit with `t` in `(t_min, t_max)` along the unit direction `dir`.
    pub fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.traverse(origin, dir, t_min, t_max, &mut |hit| {
            if best.is_none_or(|b| hit.t < b.t) {
                best = Some(hit);
            }
            (false, best.map_or(t_max, |b| b.t))
        });
        best
    }

    /// Whether anything is hit with `t` in `(t_min, t_max)`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        let mut any = false;
        self.traverse(origin, dir, t_min, t_max, &mut |_| {
            any = true;
            (true, t_max)
        });
        any
    }

    /// Visits every triangle hit; `on_hit` returns (stop, new t_max).
    fn traverse(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        mut t_max: f32,
        on_hit: &mut dyn FnMut(Hit) -> (bool, f32),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = Vec::with_capacity(64);
        stack.push(0usize);
        while let Some(i) = stack.pop() {
            let node = self.nodes[i];
            if !slab_hit(node.min, node.max, origin, dir, t_min, t_max) {
                continue;
            }
            if node.count == 0 {
                stack.push(node.start_or_right as usize);
                stack.push(i + 1);
                continue;
            }
            let start = node.start_or_right as usize;
            for &t in &self.order[start..start + node.count as usize] {
                if let Some(hit) = intersect(self.triangle(t), origin, dir, t_min, t_max) {
                    let (stop, limit) = on_hit(Hit { triangle: t, ..hit });
                    if stop {
                        return;
                    }
                    t_max = limit;
                }
            }
        }
    }
}

/// Whether the ray meets the box within `(t_min, t_max)`. An axis the ray runs parallel to
/// is tested by position: the slab formula would give 0 × ∞ = NaN for a ray in a box face.
fn slab_hit(min: Vec3, max: Vec3, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
    let (mut near, mut far) = (t_min, t_max);
    for a in 0..3 {
        let (o, d) = (origin[a], dir[a]);
        if d == 0.0 {
            if o < min[a] || o > max[a] {
                return false;
            }
            continue;
        }
        let (t0, t1) = ((min[a] - o) / d, (max[a] - o) / d);
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    near <= far
}

/// Möller–Trumbore; `triangle` of the hit is left 0 for the caller to fill.
fn intersect(tri: [Vec3; 3], origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let pv = dir.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let tv = origin - tri[0];
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = dir.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    (t > t_min && t < t_max).then_some(Hit {
        t,
        triangle: 0,
        uv: [u, v],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube's 12 triangles.
    fn cube() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let p: Vec<[f32; 3]> = (0..8)
            .map(|i| [(i & 1) as f32, (i >> 1 & 1) as f32, (i >> 2 & 1) as f32])
            .collect();
        let quads = [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ];
        let f = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (p, f)
    }

    #[test]
    fn rays_hit_a_cube_where_it_is_and_miss_beside_it() {
        let (p, f) = cube();
        let bvh = MeshBvh::new(&p, &f);
        let hit = bvh
            .closest(Vec3::new(0.5, 0.5, -2.0), Vec3::Z, 0.0, 10.0)
            .expect("hits");
        assert!((hit.t - 2.0).abs() < 1e-5);
        assert!(bvh.occluded(Vec3::new(0.3, 0.7, -1.0), Vec3::Z, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3::new(1.5, 0.5, -1.0), Vec3::Z, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3::new(0.5, 0.5, -2.0), Vec3::Z, 0.0, 1.5));
        // From inside, the far wall.
        let inside = bvh
            .closest(Vec3::splat(0.5), Vec3::X, 0.0, 10.0)
            .expect("hits");
        assert!((inside.t - 0.5).abs() < 1e-5);
    }

    #[test]
    fn the_bvh_agrees_with_testing_every_triangle() {
        // A bumpy grid of many triangles, so the tree has depth.
        let n = 40;
        let mut p = Vec::new();
        for i in 0..=n {
            for j in 0..=n {
                let (x, y) = (i as f32 / n as f32, j as f32 / n as f32);
                p.push([x, y, 0.1 * (7.0 * x).sin() * (5.0 * y).cos()]);
            }
        }
        let mut f = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let a = (i * (n + 1) + j) as u32;
                let b = a + (n + 1) as u32;
                f.push([a, b, a + 1]);
                f.push([a + 1, b, b + 1]);
            }
        }
        let bvh = MeshBvh::new(&p, &f);
        for k in 0..500 {
            let s = k as f32 * 0.618;
            let origin = Vec3::new(s.fract(), (s * 1.7).fract(), 1.0);
            let dir = Vec3::new((s * 3.1).sin() * 0.5, (s * 2.3).cos() * 0.5, -1.0).normalize();
            let brute = (0..f.len() as u32)
                .filter_map(|t| intersect(bvh.triangle(t), origin, dir, 0.0, 10.0))
                .map(|h| h.t)
                .fold(f32::INFINITY, f32::min);
            let got = bvh
                .closest(origin, dir, 0.0, 10.0)
                .map_or(f32::INFINITY, |h| h.t);
            assert_eq!(got.is_finite(), brute.is_finite(), "ray {k}");
            if brute.is_finite() {
                assert!((got - brute).abs() < 1e-5, "ray {k}: {got} against {brute}");
            }
        }
    }
}
