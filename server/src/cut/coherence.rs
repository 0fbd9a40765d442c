//! Temporal coherence of refinement (beyond the thesis): a cut node whose verdict the camera
//! has not moved far enough to change is not tested again.
//!
//! Every verdict of the pass is a threshold on a quantity that moves boundedly with the camera:
//! - frustum: the nearest plane distance n_i·(c − e) + o_i against −r;
//! - screen size: the depth z = f·(c − e), clamped at the near plane, against r·F/2 and r·F;
//! - back face: h = max over cone normals n and sphere points p of n·(e − p) against 0, which
//!   is D·cos(max(0, φ − θ_c)) + r (φ the angle between the cone axis and e − c, D = |e − c|);
//!   `ViewGeometry::cone_faces_away` is the test h < 0 in a division-free form.
//!
//! The first two are linear in the node centre's camera-space position q = B(c − e) (B the eye
//! basis; the planes are fixed in camera space while the projection is). Writing
//! c − e = (c − o) + (o − e) for a fixed pivot o (the root's centre), a camera change moves q by
//! at most ω·|c − o| + τ, where ω bounds how far B turns a unit vector and τ is how far the
//! pivot moved in camera space. An orbit about the model turns the basis but keeps the pivot
//! still (τ ≈ 0), so nodes near the middle barely move. h is 1-Lipschitz in the eye: it moves
//! by at most t = |Δe|.
//!
//! So a node tested against an earlier pose keeps its verdict while τ + ω·|c − o| is below its
//! view margin and t below its eye margin. The skip is exact, not approximate: the Update is the
//! one a full pass would produce (the tests compare the two).

use cas_protocol::view::{
    Decision, MERGE_BELOW_PX, NodeBounds, Refinement, SPLIT_ABOVE_PX, ViewGeometry,
};
use glam::Vec3;

use super::entry::CutEntry;

/// How many past poses a margin may refer to; an older node is tested again. Divides 256, so
/// an epoch's slot survives the u8 wrap.
pub(super) const POSES: usize = 64;
const _: () = assert!(256 % POSES == 0);

/// Relative slack against f32 rounding in the plane, depth and cone arithmetic (those are a few
/// operations on magnitudes up to |e| + |c|, so errors stay near 1e-6 of them).
const RELATIVE_SLACK: f32 = 1e-5;
/// Slack on the measured rotation (the basis is orthonormal to about 1e-7).
const TURN_SLACK: f32 = 1e-6;

/// The camera a margin was measured against.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pose {
    eye: Vec3,
    basis: [Vec3; 3],
    /// The pivot in camera space, B(o − e).
    pivot: Vec3,
    /// Field of view, near, far, viewport: any change invalidates every margin.
    projection: [f32; 5],
}

/// How far the camera moved from a pose to the current one.
#[derive(Clone, Copy, Debug)]
struct Motion {
    /// τ: the pivot's displacement in camera space.
    pivot: f32,
    /// ω: the most the basis turns a unit vector.
    turn: f32,
    /// t: the eye's displacement.
    eye: f32,
}

impl Motion {
    const UNKNOWN: Motion = Motion {
        pivot: f32::INFINITY,
        turn: f32::INFINITY,
        eye: f32::INFINITY,
    };
}

impl Pose {
    fn of(g: &ViewGeometry, pivot: Vec3) -> Self {
        let c = g.camera();
        let [w, h] = g.viewport_px();
        let basis = g.basis();
        let rel = pivot - g.eye();
        Pose {
            eye: g.eye(),
            basis,
            pivot: Vec3::new(basis[0].dot(rel), basis[1].dot(rel), basis[2].dot(rel)),
            projection: [c.fov_y_rad, c.near, c.far, w, h],
        }
    }

    /// The motion from `self` to `now`; unknown (infinite) when the projection differs.
    fn motion_to(&self, now: &Pose) -> Motion {
        if self.projection != now.projection {
            return Motion::UNKNOWN;
        }
        // For a rotation by θ, Σ|Δb_i|² = 8 sin²(θ/2), and the most a unit vector moves is the
        // chord 2 sin(θ/2); taken from differences, not from acos, which loses precision for
        // small angles.
        let sum_sq: f32 = (0..3)
            .map(|i| (now.basis[i] - self.basis[i]).length_squared())
            .sum();
        let scale = self.pivot.length() + now.pivot.length() + self.eye.length() + now.eye.length();
        let allowance = RELATIVE_SLACK * scale;
        Motion {
            pivot: (now.pivot - self.pivot).length() + allowance,
            turn: (0.5 * sum_sq).sqrt() + TURN_SLACK,
            eye: (now.eye - self.eye).length() + allowance,
        }
    }
}

/// What an entry's margins say about the current pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Check {
    /// Every verdict holds: the entry is skipped.
    Holds,
    /// The camera-space motion is within the view margin, so the frustum and screen-size
    /// verdicts hold (with `view_left` of that margin left from this pose on), but the eye
    /// moved past the back-face margin: only the back-face test needs doing again
    /// ([`retest_back_face`]).
    EyeOnly { view_left: f32 },
    /// Test the node.
    Test,
}

/// The poses of recent updates and, for the current one, the motion since each.
#[derive(Debug)]
pub(super) struct Coherence {
    epoch: u8,
    pivot: Vec3,
    poses: [Option<Pose>; POSES],
    motion: [Motion; POSES],
}

impl Coherence {
    /// `pivot`: a fixed point of the model (the root's centre), the origin of the distances
    /// the entries keep.
    pub fn new(pivot: Vec3) -> Self {
        Coherence {
            epoch: 0,
            pivot,
            poses: [None; POSES],
            motion: [Motion::UNKNOWN; POSES],
        }
    }

    /// Starts an update for `g`: the epoch its margins will carry.
    pub fn begin(&mut self, g: &ViewGeometry) -> u8 {
        self.epoch = self.epoch.wrapping_add(1);
        let now = Pose::of(g, self.pivot);
        for (slot, pose) in self.poses.iter().enumerate() {
            self.motion[slot] = match pose {
                Some(p) => p.motion_to(&now),
                None => Motion::UNKNOWN,
            };
        }
        self.poses[slot(self.epoch)] = Some(now);
        self.epoch
    }

    /// What `entry`'s margins say about the pose passed to the last `begin`.
    #[inline]
    pub fn check(&self, entry: &CutEntry) -> Check {
        let age = self.epoch.wrapping_sub(entry.epoch) as usize;
        if age == 0 || age >= POSES {
            return Check::Test;
        }
        let m = self.motion[slot(entry.epoch)];
        let view_used = m.pivot + m.turn * entry.dist();
        // NaN anywhere compares false: tested again.
        let view_holds = view_used < entry.view_margin();
        match (view_holds, m.eye < entry.eye_margin()) {
            (true, true) => Check::Holds,
            (true, false) => Check::EyeOnly {
                view_left: entry.view_margin() - view_used,
            },
            _ => Check::Test,
        }
    }

    pub fn pivot(&self) -> Vec3 {
        self.pivot
    }
}

fn slot(epoch: u8) -> usize {
    epoch as usize % POSES
}

/// How long a verdict holds: while the camera-space motion of the node stays below `view` and
/// the eye's motion below `eye`. `dist` is |c − o|. All zero: test it every time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Margins {
    pub view: f32,
    pub eye: f32,
    pub dist: f32,
}

impl Margins {
    pub const NONE: Margins = Margins {
        view: 0.0,
        eye: 0.0,
        dist: 0.0,
    };

    /// Positive margins (infinite allowed) with a finite distance, else none.
    #[inline]
    fn usable(self) -> Margins {
        // `!(x > 0)` also catches NaN.
        if !(self.view > 0.0 && self.eye > 0.0 && self.dist.is_finite()) {
            return Margins::NONE;
        }
        self
    }

    /// Both verdicts must hold: the smaller margins, the larger distance.
    pub fn and(self, other: Margins) -> Margins {
        Margins {
            view: self.view.min(other.view),
            eye: self.eye.min(other.eye),
            dist: self.dist.max(other.dist),
        }
        .usable()
    }
}

/// How far each deciding quantity of a node is from its threshold, as lengths.
struct Distances {
    /// Least plane distance plus radius (≥ 0 inside).
    frustum: f32,
    /// The back-face quantity h (< 0 culled).
    h: f32,
    to_split: f32,
    to_merge: f32,
    /// |c − o|.
    dist: f32,
    /// Rounding allowance taken off every margin.
    slack: f32,
}

/// The back-face quantity h of `b` from the current eye, and the rounding allowance of the
/// margins measured from it.
#[inline]
fn back_face(g: &ViewGeometry, b: &NodeBounds) -> (f32, f32) {
    let eye = g.eye();
    let to_eye = eye - b.center;
    let eye_dist = to_eye.length();
    let radius = b.radius();
    let along = b.normal_axis.dot(to_eye);
    let across = b.normal_axis.cross(to_eye).length();
    let past_cone = across * b.cone_cos - along * b.cone_sin > 0.0;
    let h = if b.cone_cos <= 0.0 && b.cone_sin >= 0.0 && radius >= 0.0 {
        // A cone of π/2 or wider is never back-face culled (`cone_faces_away`: cos(θ+β)·d =
        // cos θ·t − sin θ·r ≤ 0), wherever the eye goes: its verdict does not depend on the eye at all.
        f32::INFINITY
    } else if past_cone {
        along * b.cone_cos + across * b.cone_sin + radius
    } else {
        eye_dist + radius
    };
    let slack = RELATIVE_SLACK * (eye_dist + radius + eye.length() + b.center.length());
    (h, slack)
}

#[inline]
fn distances(g: &ViewGeometry, pivot: Vec3, b: &NodeBounds, d: &Decision) -> Distances {
    let (h, slack) = back_face(g, b);
    Distances {
        frustum: d.frustum,
        h,
        // Screen size: the depth against the split (r·F/2) and merge (r·F) depths.
        to_split: (d.depth - d.size / SPLIT_ABOVE_PX).abs(),
        to_merge: (d.depth - d.size / MERGE_BELOW_PX).abs(),
        dist: (b.center - pivot).length(),
        slack,
    }
}

/// For an entry in [`Check::EyeOnly`]: tests the back face alone. `was_culled`: its verdict
/// was a back-face cull (else it was visible, which its frustum and screen-size verdicts
/// still are). When the back-face verdict is unchanged so is the node's whole verdict, and
/// the new margins (measured from this pose) are returned: the view margin's remainder and
/// the eye margin from the new h. `None` when it flipped: the node needs its whole test.
/// The test is the one `ViewGeometry::decide` makes, so the outcome is the full test's.
#[inline]
pub(super) fn retest_back_face(
    g: &ViewGeometry,
    b: &NodeBounds,
    was_culled: bool,
    view_left: f32,
    dist: f32,
) -> Option<Margins> {
    if g.cone_faces_away(b) != was_culled {
        return None;
    }
    let (h, slack) = back_face(g, b);
    // As `verdict_margins`: a back-face cull holds while h stays negative, whatever the
    // view does; a visible node keeps its view verdicts for the rest of their margin.
    let (view, eye) = if was_culled {
        (f32::INFINITY, -h)
    } else {
        (view_left, h.abs())
    };
    let m = Margins {
        view,
        eye: eye - slack,
        dist,
    }
    .usable();
    (m != Margins::NONE).then_some(m)
}

/// How far the camera may move before `b`'s mergeable verdict (and, for an inner node, its
/// "stays" verdict) could change. None for a split candidate (its α¹ orders the splits) and
/// for non-finite bounds.
#[inline]
pub(super) fn verdict_margins(
    g: &ViewGeometry,
    pivot: Vec3,
    b: &NodeBounds,
    leaf: bool,
    d: &Decision,
) -> Margins {
    let q = distances(g, pivot, b, d);
    let (view, eye) = match d.refinement {
        // Stays culled while one of its reasons stays; the frustum's when it has both.
        Refinement::Culled if q.frustum < 0.0 => (-q.frustum, f32::INFINITY),
        Refinement::Culled => (f32::INFINITY, -q.h),
        // Stays mergeable while small (culled is mergeable too).
        Refinement::Small => (q.to_merge, f32::INFINITY),
        // A leaf is never split: only the merge threshold and culling matter.
        Refinement::Keep | Refinement::Large { .. } if leaf => {
            (q.frustum.min(q.to_merge), q.h.abs())
        }
        Refinement::Keep => (q.frustum.min(q.to_merge).min(q.to_split), q.h.abs()),
        Refinement::Large { .. } => (0.0, 0.0),
    };
    Margins {
        view: view - q.slack,
        eye: eye - q.slack,
        dist: q.dist,
    }
    .usable()
}

/// For a node decided large (visible, above the split threshold): how far the camera may move
/// before it could stop being so.
#[inline]
pub(super) fn large_margins(
    g: &ViewGeometry,
    pivot: Vec3,
    b: &NodeBounds,
    d: &Decision,
) -> Margins {
    if !matches!(d.refinement, Refinement::Large { .. }) {
        return Margins::NONE;
    }
    let q = distances(g, pivot, b, d);
    Margins {
        view: q.frustum.min(q.to_split) - q.slack,
        eye: q.h.abs() - q.slack,
        dist: q.dist,
    }
    .usable()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cut::tests::camera;

    #[test]
    fn only_a_cone_that_can_be_culled_depends_on_the_eye() {
        let g = ViewGeometry::new(&camera([0.0, 0.0, 5.0], [0.0; 3]), [1024, 1024]);
        // A visible leaf seen nearly edge-on (axis almost across the line of sight), so its
        // back-face quantity is small: with a narrow cone the eye may barely move.
        let axis = Vec3::new(1.0, 0.0, 0.02).normalize();
        for (half_angle, eye_is_free) in [(0.3f32, false), (std::f32::consts::FRAC_PI_2, true)] {
            let b = NodeBounds::from_sphere_cone(Vec3::ZERO, 0.01, axis, half_angle);
            let d = g.decide(&b);
            assert!(!d.refinement.is_mergeable(), "visible");
            let m = verdict_margins(&g, Vec3::ZERO, &b, true, &d);
            assert!(m.view > 0.0, "{m:?}");
            assert_eq!(
                m.eye.is_infinite(),
                eye_is_free,
                "half-angle {half_angle}: {m:?}"
            );
            if !eye_is_free {
                assert!(m.eye < 5.0, "{m:?}");
            }
        }
    }
}
