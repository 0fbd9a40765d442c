//! The viewer's camera: an orbit around a target (yaw, pitch, distance) with pan, zoom and a
//! fly mode that moves eye and target together, plus fitting a model's bounding box into
//! view. Produces the protocol's [`Camera`] (model-local), so what the viewer draws is what
//! it reports to the server.

use cas_protocol::msg::Camera;
use glam::Vec3;

/// Which model axis points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// Meshes and most scans.
    #[default]
    Y,
    /// LIDAR and other geographic data.
    Z,
}

impl UpAxis {
    pub fn vector(self) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::Y,
            UpAxis::Z => Vec3::Z,
        }
    }

    /// The model's own hint when the server sends one, else [`UpAxis::guess`] from its box.
    pub fn for_model(info: &cas_protocol::msg::ModelInfo) -> Self {
        match info.up {
            Some(cas_protocol::msg::UpAxisHint::Z) => UpAxis::Z,
            Some(cas_protocol::msg::UpAxisHint::Y) => UpAxis::Y,
            None => {
                let q = &info.codec.quant;
                UpAxis::guess(Vec3::from(q.bbox_min), Vec3::from(q.bbox_max))
            }
        }
    }

    /// Z when the box is much flatter in z than across (terrain), else Y.
    pub fn guess(bbox_min: Vec3, bbox_max: Vec3) -> Self {
        let e = bbox_max - bbox_min;
        if e.z < 0.5 * e.x.min(e.y) {
            UpAxis::Z
        } else {
            UpAxis::Y
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target: Vec3,
    pub distance: f32,
    /// Around the up axis, radians; 0 looks along −front (from the front).
    pub yaw: f32,
    /// Above the horizontal plane, radians, within ±89°.
    pub pitch: f32,
    pub up: UpAxis,
    pub fov_y_rad: f32,
    /// Size of the model, for clip planes and movement speeds.
    pub scene_radius: f32,
}

const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;

impl OrbitCamera {
    /// The whole box in view from the front, a little above.
    /// [`OrbitCamera::fit`] to an opened model's bounding box.
    pub fn fit_model(info: &cas_protocol::msg::ModelInfo, up: UpAxis) -> Self {
        let q = &info.codec.quant;
        Self::fit(Vec3::from(q.bbox_min), Vec3::from(q.bbox_max), up)
    }

    pub fn fit(bbox_min: Vec3, bbox_max: Vec3, up: UpAxis) -> Self {
        let radius = (0.5 * (bbox_max - bbox_min).length()).max(1e-6);
        let fov_y_rad = std::f32::consts::FRAC_PI_4;
        OrbitCamera {
            target: 0.5 * (bbox_min + bbox_max),
            distance: 1.05 * radius / (0.5 * fov_y_rad).sin(),
            yaw: 0.0,
            pitch: 0.25,
            up,
            fov_y_rad,
            scene_radius: radius,
        }
    }

    /// An orbit camera that reproduces `camera` (eye, target; its up decides the axis).
    pub fn from_camera(camera: &Camera, scene_radius: f32) -> Self {
        let up = if Vec3::from(camera.up).z.abs() > Vec3::from(camera.up).y.abs() {
            UpAxis::Z
        } else {
            UpAxis::Y
        };
        let target = Vec3::from(camera.target);
        let offset = Vec3::from(camera.eye) - target;
        let distance = offset.length().max(1e-6);
        let d = offset / distance;
        let (h, front, side) = Self::basis(up);
        let pitch = d
            .dot(h)
            .clamp(-1.0, 1.0)
            .asin()
            .clamp(-MAX_PITCH, MAX_PITCH);
        let yaw = d.dot(side).atan2(d.dot(front));
        OrbitCamera {
            target,
            distance,
            yaw,
            pitch,
            up,
            fov_y_rad: camera.fov_y_rad,
            scene_radius,
        }
    }

    /// (up, front, side): front is where the eye sits at yaw 0.
    fn basis(up: UpAxis) -> (Vec3, Vec3, Vec3) {
        match up {
            UpAxis::Y => (Vec3::Y, Vec3::Z, Vec3::X),
            UpAxis::Z => (Vec3::Z, -Vec3::Y, Vec3::X),
        }
    }

    /// Unit vector from the target to the eye.
    pub fn direction(&self) -> Vec3 {
        let (h, front, side) = Self::basis(self.up);
        let (sp, cp) = self.pitch.sin_cos();
        let (sy, cy) = self.yaw.sin_cos();
        (front * cy + side * sy) * cp + h * sp
    }

    pub fn eye(&self) -> Vec3 {
        self.target + self.direction() * self.distance
    }

    pub fn camera(&self) -> Camera {
        Camera {
            eye: self.eye().into(),
            target: self.target.into(),
            up: self.up.vector().into(),
            fov_y_rad: self.fov_y_rad,
            near: (1e-3 * self.distance).max(1e-5 * self.scene_radius),
            far: self.distance + 2.0 * self.scene_radius,
        }
    }

    /// Turns about the target so that [`OrbitCamera::direction`] is `direction` (pitch within
    /// ±89°); a zero or non-finite direction leaves the camera as it is.
    pub fn look_from(&mut self, direction: Vec3) {
        let d = direction.normalize_or_zero();
        if d == Vec3::ZERO || !d.is_finite() {
            return;
        }
        let (h, front, side) = Self::basis(self.up);
        self.pitch = d
            .dot(h)
            .clamp(-1.0, 1.0)
            .asin()
            .clamp(-MAX_PITCH, MAX_PITCH);
        self.yaw = d
            .dot(side)
            .atan2(d.dot(front))
            .rem_euclid(std::f32::consts::TAU);
    }

    pub fn orbit(&mut self, d_yaw: f32, d_pitch: f32) {
        self.yaw = (self.yaw + d_yaw).rem_euclid(std::f32::consts::TAU);
        self.pitch = (self.pitch + d_pitch).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Moves the target in the image plane by a drag of `dx_px`, `dy_px`.
    pub fn pan(&mut self, dx_px: f32, dy_px: f32, viewport_h_px: f32) {
        let world_per_px =
            2.0 * self.distance * (0.5 * self.fov_y_rad).tan() / viewport_h_px.max(1.0);
        let forward = -self.direction();
        let right = forward.cross(self.up.vector()).normalize_or_zero();
        let up = right.cross(forward);
        self.target += (-dx_px * right + dy_px * up) * world_per_px;
    }

    /// `factor` < 1 moves closer.
    pub fn zoom(&mut self, factor: f32) {
        let min = 1e-4 * self.scene_radius;
        self.distance = (self.distance * factor).clamp(min, 1e3 * self.scene_radius);
    }

    /// Flies eye and target together: forward along the view, right, and up the up axis, in
    /// world units.
    pub fn fly(&mut self, forward: f32, right: f32, up: f32) {
        let f = -self.direction();
        let r = f.cross(self.up.vector()).normalize_or_zero();
        self.target += f * forward + r * right + self.up.vector() * up;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitted_box_is_inside_the_frustum_and_round_trips() {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 1.0, 2.0));
        let orbit = OrbitCamera::fit(lo, hi, UpAxis::Y);
        let cam = orbit.camera();
        let g = cas_protocol::view::ViewGeometry::new(&cam, [640, 480]);
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            assert!(g.sphere_in_frustum(c, 0.0), "corner {c}");
        }
        let back = OrbitCamera::from_camera(&cam, orbit.scene_radius);
        assert!((back.eye() - orbit.eye()).length() < 1e-4);
        assert_eq!(
            UpAxis::guess(Vec3::ZERO, Vec3::new(100.0, 80.0, 10.0)),
            UpAxis::Z
        );
        assert_eq!(UpAxis::guess(lo, hi), UpAxis::Y);
    }
}
