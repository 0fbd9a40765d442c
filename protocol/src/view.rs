//! View math shared by the server's refinement and every client (thesis §3.2.4, §5.2.3): a
//! [`Camera`] turned into frustum planes and a focal length in pixels, the culling tests
//! (sphere γσ_p¹ against the frustum, normal cone of half-angle γσ_n¹ for back faces), the
//! screen extents α^i = γσ_p^i·F/z and the Table 3.1 point count. Both ends call these same
//! functions on the same decoded nodes, so the node a client draws is the node the server
//! refined for. Pure f32 math, no I/O: it compiles for wasm32.

use glam::{Mat4, Vec3, Vec4};

use crate::msg::Camera;
use crate::point_count::{GAMMA, point_draw};
use crate::sp::SpNode;

/// A visible node whose largest screen extent α¹ is above this many pixels is split (§5.2.3).
pub const SPLIT_ABOVE_PX: f32 = 2.0;
/// Two sibling nodes whose α¹ are both below this many pixels merge into their parent.
pub const MERGE_BELOW_PX: f32 = 1.0;

/// What the §5.2.3 thresholds ask of a node for one view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refinement {
    /// Culled: generates nothing; may merge with a culled (or small) sibling.
    Culled,
    /// Visible with α¹ < [`MERGE_BELOW_PX`]: may merge with its sibling.
    Small,
    /// Visible and between the thresholds: stays.
    Keep,
    /// Visible with α¹ > [`SPLIT_ABOVE_PX`] (in pixels): split it, unless it is a leaf.
    Large { alpha_px: f32 },
}

impl Refinement {
    /// Culled or small: one half of a pair that may merge.
    pub fn is_mergeable(self) -> bool {
        matches!(self, Refinement::Culled | Refinement::Small)
    }
}

/// A verdict and the quantities it was decided on ([`ViewGeometry::decide`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub refinement: Refinement,
    /// Least plane distance of μ_p plus the radius γσ_p¹: ≥ 0 inside the frustum.
    pub frustum: f32,
    /// Depth of μ_p, clamped to the near plane.
    pub depth: f32,
    /// γσ_p¹·F: above [`SPLIT_ABOVE_PX`]·depth the node is large, below
    /// [`MERGE_BELOW_PX`]·depth small.
    pub size: f32,
}

/// Why a node generates no points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CullReason {
    /// Its sphere γσ_p¹ lies outside a frustum plane.
    Frustum,
    /// Every normal of its cone faces away from the eye.
    BackFace,
}

/// Outcome of the culling tests for one node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    Culled(CullReason),
    Visible,
}

impl Visibility {
    pub fn is_visible(self) -> bool {
        self == Visibility::Visible
    }
}

/// The numbers of one node that culling and screen size need, taken from a decoded node once
/// so the per-frame tests touch 44 bytes instead of a whole [`SpNode`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeBounds {
    /// μ_p, model-local.
    pub center: Vec3,
    /// γσ_p¹ ≥ γσ_p² ≥ γσ_p³; `.x` is the bounding-sphere radius.
    pub gamma_sigma_p: Vec3,
    /// f_n³, the mean normal (axis of the normal cone).
    pub normal_axis: Vec3,
    /// sin and cos of the cone half-angle γσ_n¹; a cone of π/2 or wider stores (1, 0) and
    /// is never back-face culled.
    pub cone_sin: f32,
    pub cone_cos: f32,
}

impl NodeBounds {
    pub fn from_node(node: &SpNode) -> Self {
        let cone = Self::cone_of(GAMMA * node.sigma_n.x);
        Self::with_cone(node.mu_p, node.sigma_p, node.frame_n[2], cone)
    }

    /// [`Self::from_node`] from the fields it reads (μ_p, σ_p, f_n³) and the cone's (sin, cos)
    /// already taken by [`Self::cone_of`] (γσ_n¹): a decoder that looks them up per σ_n class.
    #[inline]
    pub fn with_cone(
        mu_p: Vec3,
        sigma_p: Vec3,
        axis: Vec3,
        (cone_sin, cone_cos): (f32, f32),
    ) -> Self {
        NodeBounds {
            center: mu_p,
            gamma_sigma_p: sigma_p * GAMMA,
            normal_axis: axis,
            cone_sin,
            cone_cos,
        }
    }

    /// (sin, cos) of a cone half-angle; π/2 or wider (or not finite) is stored as (1, 0), a
    /// cone that is never back-face culled.
    #[inline]
    pub fn cone_of(half_angle: f32) -> (f32, f32) {
        if half_angle.is_finite() && half_angle < std::f32::consts::FRAC_PI_2 {
            half_angle.max(0.0).sin_cos()
        } else {
            (1.0, 0.0)
        }
    }

    /// Culling data of a bounding sphere and a normal cone (differential points: the sphere
    /// and cone of a node's whole subtree on the server, of its own patch on a client). Screen
    /// size is then the sphere's: all three extents are `radius`.
    pub fn from_sphere_cone(center: Vec3, radius: f32, axis: Vec3, half_angle: f32) -> Self {
        let (cone_sin, cone_cos) = Self::cone_of(half_angle);
        NodeBounds {
            center,
            gamma_sigma_p: Vec3::splat(radius),
            normal_axis: axis,
            cone_sin,
            cone_cos,
        }
    }

    /// Culling data of one DP's own patch ([`crate::dp::DpNode::patch_reach`]).
    pub fn from_dp(node: &crate::dp::DpNode) -> Self {
        let (radius, spread) = node.patch_reach();
        Self::from_sphere_cone(node.position, radius, node.normal(), spread)
    }

    /// Radius of the bounding sphere, γσ_p¹.
    pub fn radius(&self) -> f32 {
        self.gamma_sigma_p.x
    }

    #[inline]
    fn is_finite(&self) -> bool {
        // `&` rather than `&&`: no branches in the per-node hot path.
        self.center.is_finite() & self.gamma_sigma_p.is_finite() & self.normal_axis.is_finite()
    }
}

/// A camera and viewport prepared for many node tests: an orthonormal eye basis, the six
/// inward frustum planes and the focal length in pixels.
///
/// Built from any camera without panicking; for a camera that fails
/// [`crate::msg::View::validate`] the answers are meaningless (NaN compares false, so such
/// nodes read as visible with zero extent), which is why the server validates first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewGeometry {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// Inward planes (normal, offset): a point p is inside when `n·p + w ≥ 0`.
    planes: [Vec4; 6],
    /// The same planes by component, so the six distances vectorize without branches.
    plane_x: [f32; 6],
    plane_y: [f32; 6],
    plane_z: [f32; 6],
    plane_w: [f32; 6],
    near: f32,
    far: f32,
    tan_half_x: f32,
    tan_half_y: f32,
    /// F: distance of the image plane in pixels, viewport_h / (2 tan(fov_y/2)).
    focal_px: f32,
    viewport_px: [f32; 2],
    camera: Camera,
}

impl ViewGeometry {
    pub fn new(camera: &Camera, viewport_px: [u32; 2]) -> Self {
        let eye = Vec3::from(camera.eye);
        let forward = (Vec3::from(camera.target) - eye).normalize();
        let right = forward.cross(Vec3::from(camera.up)).normalize();
        let up = right.cross(forward);
        let [w, h] = viewport_px.map(|v| v.max(1) as f32);
        let tan_half_y = (camera.fov_y_rad * 0.5).tan();
        let tan_half_x = tan_half_y * w / h;
        // `offset` is the signed distance of the plane from the eye along the unit normal.
        let plane = |normal: Vec3, offset: f32| {
            let n = normal.normalize();
            n.extend(-n.dot(eye) + offset)
        };
        let planes = [
            plane(forward, -camera.near),
            plane(-forward, camera.far),
            plane(right + forward * tan_half_x, 0.0),
            plane(-right + forward * tan_half_x, 0.0),
            plane(up + forward * tan_half_y, 0.0),
            plane(-up + forward * tan_half_y, 0.0),
        ];
        ViewGeometry {
            eye,
            forward,
            right,
            up,
            planes,
            plane_x: planes.map(|p| p.x),
            plane_y: planes.map(|p| p.y),
            plane_z: planes.map(|p| p.z),
            plane_w: planes.map(|p| p.w),
            near: camera.near,
            far: camera.far,
            tan_half_x,
            tan_half_y,
            focal_px: h / (2.0 * tan_half_y),
            viewport_px: [w, h],
            camera: *camera,
        }
    }

    /// F, the focal length in pixels.
    pub fn focal_px(&self) -> f32 {
        self.focal_px
    }

    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// The orthonormal eye basis: right, up, forward.
    pub fn basis(&self) -> [Vec3; 3] {
        [self.right, self.up, self.forward]
    }

    /// Near-plane distance (depths are clamped to it for screen size).
    pub fn near(&self) -> f32 {
        self.near
    }

    /// The camera and viewport this geometry was built from.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn viewport_px(&self) -> [f32; 2] {
        self.viewport_px
    }

    /// The six inward frustum planes: near, far, left, right, bottom, top.
    pub fn frustum_planes(&self) -> [Vec4; 6] {
        self.planes
    }

    /// Right-handed view matrix (camera looks down −z).
    pub fn view_from_model(&self) -> Mat4 {
        let c = &self.camera;
        Mat4::look_at_rh(c.eye.into(), c.target.into(), c.up.into())
    }

    /// Perspective projection to wgpu clip space (depth 0..1).
    pub fn clip_from_view(&self) -> Mat4 {
        let aspect = self.viewport_px[0] / self.viewport_px[1];
        Mat4::perspective_rh(self.camera.fov_y_rad, aspect, self.near, self.far)
    }

    /// Depth of a point along the view direction.
    #[inline]
    pub fn depth(&self, p: Vec3) -> f32 {
        self.forward.dot(p - self.eye)
    }

    /// True when a sphere lies at least partly inside all six planes (conservative near the
    /// frustum's edges, as plane tests are).
    #[inline]
    pub fn sphere_in_frustum(&self, center: Vec3, radius: f32) -> bool {
        self.nearest_plane_distance(center) >= -radius
    }

    /// The least signed distance of a point from the six inward planes (negative outside).
    #[inline]
    pub fn nearest_plane_distance(&self, p: Vec3) -> f32 {
        let mut nearest = f32::INFINITY;
        for i in 0..6 {
            let d = self.plane_x[i] * p.x
                + self.plane_y[i] * p.y
                + self.plane_z[i] * p.z
                + self.plane_w[i];
            nearest = nearest.min(d);
        }
        nearest
    }

    /// Back-face test of a normal cone placed on a sphere: culled when the angle between the
    /// cone axis and the direction to the eye exceeds π/2 + cone half-angle + the half-angle
    /// the sphere subtends, i.e. no normal of the cone can see the eye from any point of the
    /// sphere. An eye inside the sphere, or a combined angle of π/2 or more, never culls.
    #[inline]
    pub fn cone_faces_away(&self, b: &NodeBounds) -> bool {
        let to_eye = self.eye - b.center;
        let dist_sq = to_eye.length_squared();
        let radius = b.radius();
        // With sin β = r/d and cos β = t/d (t the tangent length), the conditions
        // cos(θ+β) > 0 and axis·to_eye < −d·sin(θ+β) scale by d into division-free forms.
        // An eye inside the sphere gives t = 0, so cos(θ+β)·d ≤ 0: never culled.
        let tangent = (dist_sq - radius * radius).max(0.0).sqrt();
        let cos_sum_d = b.cone_cos * tangent - b.cone_sin * radius;
        let sin_sum_d = b.cone_sin * tangent + b.cone_cos * radius;
        (cos_sum_d > 0.0) & (b.normal_axis.dot(to_eye) < -sin_sum_d)
    }

    /// Frustum test first (the common reason), then the normal cone. A node with non-finite
    /// bounds is culled: it has no place on screen.
    #[inline]
    pub fn visibility(&self, b: &NodeBounds) -> Visibility {
        if !b.is_finite() || !self.sphere_in_frustum(b.center, b.radius()) {
            Visibility::Culled(CullReason::Frustum)
        } else if self.cone_faces_away(b) {
            Visibility::Culled(CullReason::BackFace)
        } else {
            Visibility::Visible
        }
    }

    /// α^i = γσ_p^i·F/z in pixels, z the depth of μ_p. A node at or behind the near plane is
    /// sized as if it were on it (the largest size the view allows, so it gets split rather
    /// than dropped); a non-finite depth gives zero extents.
    pub fn extents_px(&self, b: &NodeBounds) -> [f32; 3] {
        let z = self.depth(b.center);
        if !z.is_finite() {
            return [0.0; 3];
        }
        let px_per_unit = self.focal_px / z.max(self.near);
        (b.gamma_sigma_p * px_per_unit).to_array()
    }

    /// α¹ alone: the screen error that split and merge decisions compare.
    #[inline]
    pub fn largest_extent_px(&self, b: &NodeBounds) -> f32 {
        let z = self.depth(b.center);
        if !z.is_finite() {
            return 0.0;
        }
        b.gamma_sigma_p.x * self.focal_px / z.max(self.near)
    }

    /// Culling and the split/merge thresholds in one go, comparing γσ_p¹·F against the
    /// thresholds times the depth so only a split candidate pays a division.
    #[inline]
    pub fn refinement(&self, b: &NodeBounds) -> Refinement {
        self.decide(b).refinement
    }

    /// [`Self::refinement`] with the quantities it was decided on, for a caller that tracks how
    /// close a verdict came to changing (the server skips nodes a camera step cannot change).
    /// Every test is evaluated, without short cuts, so the per-node path has few branches.
    #[inline]
    pub fn decide(&self, b: &NodeBounds) -> Decision {
        let radius = b.radius();
        let nearest = self.nearest_plane_distance(b.center);
        let depth = self.depth(b.center).max(self.near);
        let size = radius * self.focal_px;
        let visible = b.is_finite() & (nearest >= -radius) & !self.cone_faces_away(b);
        let refinement = if !visible {
            Refinement::Culled
        } else if size > SPLIT_ABOVE_PX * depth {
            Refinement::Large {
                alpha_px: size / depth,
            }
        } else if size < MERGE_BELOW_PX * depth {
            Refinement::Small
        } else {
            Refinement::Keep
        };
        Decision {
            refinement,
            frustum: nearest + radius,
            depth,
            size,
        }
    }

    /// Points the client generates for the node: 0 outside the frustum, else Table 3.1, grown
    /// past 4 px by [`point_draw`]. Back-facing nodes count: the default client draws them (they fill the thinned rims of
    /// the front surface's nodes along occluding contours).
    pub fn points_to_generate(&self, b: &NodeBounds) -> u32 {
        if b.is_finite() && self.sphere_in_frustum(b.center, b.radius()) {
            point_draw(self.extents_px(b)).count
        } else {
            0
        }
    }

    /// Whether the node's projected sphere overlaps the window `[x, y, w, h]` (viewport pixels,
    /// origin top-left, y down). A sphere reaching the near plane covers the whole screen.
    pub fn sphere_touches_window(&self, b: &NodeBounds, window_px: [u32; 4]) -> bool {
        let v = b.center - self.eye;
        let z = self.forward.dot(v);
        let radius = b.radius();
        if !(z.is_finite() && radius.is_finite()) {
            return false;
        }
        let [x0, y0, ww, wh] = window_px.map(|c| c as f32);
        if z - radius <= self.near {
            return true;
        }
        let [w, h] = self.viewport_px;
        let cx = (self.right.dot(v) / (z * self.tan_half_x) + 1.0) * 0.5 * w;
        let cy = (1.0 - self.up.dot(v) / (z * self.tan_half_y)) * 0.5 * h;
        // Conservative: the sphere seen from its nearest depth.
        let r_px = self.focal_px * radius / (z - radius);
        cx + r_px >= x0 && cx - r_px <= x0 + ww && cy + r_px >= y0 && cy - r_px <= y0 + wh
    }
}

/// α^i of a decoded node for a camera and viewport.
pub fn node_screen_extents_px(node: &SpNode, camera: &Camera, viewport_px: [u32; 2]) -> [f32; 3] {
    ViewGeometry::new(camera, viewport_px).extents_px(&NodeBounds::from_node(node))
}

/// Culling tests of a decoded node (the viewport's aspect ratio shapes the frustum).
pub fn node_visible(node: &SpNode, camera: &Camera, viewport_px: [u32; 2]) -> Visibility {
    ViewGeometry::new(camera, viewport_px).visibility(&NodeBounds::from_node(node))
}

/// Points to generate for a decoded node: 0 when culled, else Table 3.1.
pub fn points_to_generate(node: &SpNode, camera: &Camera, viewport_px: [u32; 2]) -> u32 {
    ViewGeometry::new(camera, viewport_px).points_to_generate(&NodeBounds::from_node(node))
}

#[cfg(test)]
mod tests;
