//! The approximate tests of the simplification (§3.1.3): Enclosed(p) by clipping test line
//! segments of r_p against the neighbours' rectangles (Fig 3.3), Overlaps(q1, q2) (Fig 3.4),
//! and the normal-agreement term of the redundancy factor (eq. 3.2). Everything is on tangent
//! planes, in f64; rectangles here are the ones used for simplification (scaled down).

use cas_protocol::dp::DpNode;
use glam::DVec3;

/// A DP as the simplification sees it: its tangent plane τ_p and (scaled) rectangle r_p.
#[derive(Clone, Copy, Debug)]
pub struct TangentRect {
    pub origin: DVec3,
    pub u: DVec3,
    pub v: DVec3,
    pub normal: DVec3,
    pub half: [f64; 2],
}

/// Two DPs whose normals differ by more than this (cos) are never neighbours: projecting one
/// tangent plane onto a steeply tilted or opposite one (the far side of a thin part) would
/// "cover" area that is not there.
pub const MIN_NEIGHBOUR_COS: f64 = 0.5;
/// Leftover pieces of a test line shorter than this fraction of it count as covered.
const LEFTOVER_TOLERANCE: f64 = 1e-4;

impl TangentRect {
    pub fn new(node: &DpNode, scale: f64) -> Self {
        let u = node.dir_u.as_dvec3();
        let v = node.dir_v.as_dvec3();
        Self {
            origin: node.position.as_dvec3(),
            u,
            v,
            normal: u.cross(v),
            half: [
                f64::from(node.half_extent[0]) * scale,
                f64::from(node.half_extent[1]) * scale,
            ],
        }
    }

    pub fn point(&self, uv: [f64; 2]) -> DVec3 {
        self.origin + self.u * uv[0] + self.v * uv[1]
    }

    /// Coordinates of the orthographic projection of `point` onto this plane.
    pub fn coords(&self, point: DVec3) -> [f64; 2] {
        let d = point - self.origin;
        [d.dot(self.u), d.dot(self.v)]
    }

    /// Coordinates on this plane of `point` moved along `dir` until it meets the plane.
    fn coords_along(&self, point: DVec3, dir: DVec3) -> [f64; 2] {
        let t = (self.origin - point).dot(self.normal) / dir.dot(self.normal);
        self.coords(point + dir * t)
    }

    fn contains(&self, uv: [f64; 2]) -> bool {
        uv[0].abs() <= self.half[0] && uv[1].abs() <= self.half[1]
    }

    /// The corners, counter-clockwise.
    fn corners(&self) -> [DVec3; 4] {
        let [a, b] = self.half;
        [
            self.point([a, b]),
            self.point([-a, b]),
            self.point([-a, -b]),
            self.point([a, -b]),
        ]
    }

    /// Half diagonal of the rectangle.
    pub fn radius(&self) -> f64 {
        (self.half[0] * self.half[0] + self.half[1] * self.half[1]).sqrt()
    }

    pub fn agrees_with(&self, other: &TangentRect) -> bool {
        self.normal.dot(other.normal) > MIN_NEIGHBOUR_COS
    }
}

/// Parameter interval [t0, t1] of the segment `from + t (to − from)`, t ∈ [0, 1], inside the
/// box [−a, a] × [−b, b] (Liang–Barsky); `None` if it misses.
fn clip_to_box(from: [f64; 2], to: [f64; 2], half: [f64; 2]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for axis in 0..2 {
        let d = to[axis] - from[axis];
        for (p, q) in [(-d, from[axis] + half[axis]), (d, half[axis] - from[axis])] {
            if p == 0.0 {
                if q < 0.0 {
                    return None;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Fig 3.3: the eight test segments of r_p (two midlines, two diagonals, four edges), each
/// clipped against the neighbours' rectangles after projection along n̂_p onto their planes.
/// p is enclosed when nothing of any segment is left.
pub fn enclosed(p: &TangentRect, neighbours: impl Iterator<Item = TangentRect> + Clone) -> bool {
    let [a, b] = p.half;
    let lines: [([f64; 2], [f64; 2]); 8] = [
        ([-a, 0.0], [a, 0.0]),
        ([0.0, -b], [0.0, b]),
        ([-a, -b], [a, b]),
        ([-a, b], [a, -b]),
        ([a, b], [-a, b]),
        ([-a, b], [-a, -b]),
        ([-a, -b], [a, -b]),
        ([a, -b], [a, b]),
    ];
    lines
        .iter()
        .all(|&(from, to)| segment_covered(p, p.point(from), p.point(to), neighbours.clone()))
}

fn segment_covered(
    p: &TangentRect,
    from: DVec3,
    to: DVec3,
    neighbours: impl Iterator<Item = TangentRect>,
) -> bool {
    let mut open = vec![(0.0f64, 1.0f64)];
    for q in neighbours {
        if !p.agrees_with(&q) {
            continue;
        }
        // Projection along n̂_p onto τ_q is affine, so it maps t to the same t.
        let (qa, qb) = (q.coords_along(from, p.normal), q.coords_along(to, p.normal));
        let Some((c0, c1)) = clip_to_box(qa, qb, q.half) else {
            continue;
        };
        let mut next = Vec::with_capacity(open.len() + 1);
        for &(t0, t1) in &open {
            if c1 <= t0 || c0 >= t1 {
                next.push((t0, t1));
                continue;
            }
            if c0 - t0 > LEFTOVER_TOLERANCE {
                next.push((t0, c0));
            }
            if t1 - c1 > LEFTOVER_TOLERANCE {
                next.push((c1, t1));
            }
        }
        open = next;
        if open.is_empty() {
            return true;
        }
    }
    open.is_empty()
}

/// Fig 3.4: OverlapTest(q1, q2) || OverlapTest(q2, q1).
pub fn overlaps(q1: &TangentRect, q2: &TangentRect) -> bool {
    q1.agrees_with(q2) && !too_far(q1, q2) && (overlap_test(q1, q2) || overlap_test(q2, q1))
}

/// Quick reject: r_q1 projects into the disc of its half diagonal around x_q1's projection, so
/// if that centre is farther from x_q2 on τ_q2 (and vice versa) than the two half diagonals,
/// neither OverlapTest can succeed.
fn too_far(q1: &TangentRect, q2: &TangentRect) -> bool {
    let reach = q1.radius() + q2.radius();
    let d = q1.origin - q2.origin;
    let tangential = |n: DVec3| (d.length_squared() - d.dot(n).powi(2)).max(0.0);
    tangential(q2.normal) > reach * reach && tangential(q1.normal) > reach * reach
}

fn overlap_test(q1: &TangentRect, q2: &TangentRect) -> bool {
    if q2.contains(q2.coords(q1.origin)) {
        return true;
    }
    let corners = q1.corners().map(|c| q2.coords(c));
    if corners.iter().any(|&c| q2.contains(c)) {
        return true;
    }
    (0..4).any(|k| clip_to_box(corners[k], corners[(k + 1) % 4], q2.half).is_some())
}

/// The pair term of eq. 3.2: (|⟨N_q, N_p(u_qp, v_qp)⟩| + |⟨N_p, N_q(u_pq, v_pq)⟩|) / 2, where
/// (u_qp, v_qp) is x_q projected onto τ_p and N_p(·) the extrapolated normal of eq. 2.6 / 5.3.
pub fn normal_agreement(p: &DpNode, q: &DpNode) -> f64 {
    let term = |a: &DpNode, b: &DpNode| {
        let d = b.position - a.position;
        let predicted = a.normal_at(d.dot(a.dir_u), d.dot(a.dir_v));
        f64::from(b.normal().dot(predicted).abs())
    };
    0.5 * (term(p, q) + term(q, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(x: f64, y: f64, half: f64) -> TangentRect {
        TangentRect {
            origin: DVec3::new(x, y, 0.0),
            u: DVec3::X,
            v: DVec3::Y,
            normal: DVec3::Z,
            half: [half, half],
        }
    }

    #[test]
    fn four_quadrant_rects_enclose_the_centre_one() {
        let p = flat(0.0, 0.0, 1.0);
        let around = [
            flat(0.5, 0.5, 0.6),
            flat(-0.5, 0.5, 0.6),
            flat(-0.5, -0.5, 0.6),
            flat(0.5, -0.5, 0.6),
        ];
        assert!(enclosed(&p, around.iter().copied()));
        assert!(!enclosed(&p, around[..3].iter().copied()));
        // Neighbours facing the other way (the far side of a thin sheet) do not count.
        let flipped = around.map(|mut r| {
            r.normal = -r.normal;
            r.v = -r.v;
            r
        });
        assert!(!enclosed(&p, flipped.iter().copied()));
    }

    #[test]
    fn overlap_cases_of_fig_3_4() {
        let a = flat(0.0, 0.0, 1.0);
        assert!(overlaps(&a, &flat(1.5, 0.0, 1.0)));
        assert!(!overlaps(&a, &flat(2.5, 0.0, 0.4)));
        // Contained entirely: caught by the centre test of the other direction.
        assert!(overlaps(&a, &flat(0.2, 0.1, 0.1)));
        // Crossing without any corner inside the other (a plus sign).
        let wide = TangentRect {
            half: [2.0, 0.2],
            ..flat(1.5, 0.0, 0.0)
        };
        let tall = TangentRect {
            half: [0.2, 2.0],
            ..flat(0.0, 1.5, 0.0)
        };
        assert!(overlaps(&wide, &tall));
    }
}
