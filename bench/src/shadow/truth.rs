//! The ground truth of `super`: the input mesh ray cast for every pixel of the camera, with
//! exact shadow rays from each hit point to the light (its centre, and its sample points).

use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_server::import::PointCloud;
use cas_server::shadow::Light;
use glam::Vec3;
use rayon::prelude::*;

use super::bvh::MeshBvh;

/// One pixel's ground truth.
#[derive(Clone, Copy)]
pub(super) struct Sample {
    pub(super) point: Vec3,
    pub(super) normal: Vec3,
    pub(super) hard_lit: bool,
    pub(super) soft_lit: f32,
}

/// The light used when none is given: a sun from the viewer's upper left, in front of
/// the model, so that most of what is seen is lit and cast shadows fall in view; angular
/// radius 0.08 rad (soft shadows).
pub fn default_light(camera: &Camera) -> Light {
    let [right, up, forward] = ViewGeometry::new(camera, [1, 1]).basis();
    Light::Directional {
        toward: (up * 0.8 - right * 0.9 - forward * 0.6).normalize(),
        angular_radius_rad: 0.08,
    }
}

/// Unit ray direction through the centre of pixel (x, y).
/// `basis` is the eye's right, up and forward.
fn pixel_ray(basis: [Vec3; 3], camera: &Camera, size: [u32; 2], x: u32, y: u32) -> Vec3 {
    let [right, up, forward] = basis;
    let tan_y = (camera.fov_y_rad * 0.5).tan();
    let tan_x = tan_y * size[0] as f32 / size[1] as f32;
    let sx = ((x as f32 + 0.5) / size[0] as f32 * 2.0 - 1.0) * tan_x;
    let sy = (1.0 - (y as f32 + 0.5) / size[1] as f32 * 2.0) * tan_y;
    (forward + right * sx + up * sy).normalize()
}

/// What the ground truth is cast for.
pub(super) struct Scene<'a> {
    pub(super) camera: &'a Camera,
    pub(super) size: [u32; 2],
    pub(super) light: &'a Light,
    /// Where a directional light is placed ([`Light::sphere_from`]).
    pub(super) far_m: f32,
    /// The light's unit sample directions (empty: hard shadows only).
    pub(super) samples: &'a [Vec3],
    /// Shadow rays start this far off the surface, along its geometric normal.
    pub(super) offset_m: f32,
}

/// Ray casts the mesh for every pixel: `None` where it is not covered.
pub(super) fn ground_truth(bvh: &MeshBvh, mesh: &PointCloud, scene: &Scene) -> Vec<Option<Sample>> {
    let Scene {
        camera,
        size,
        light,
        far_m,
        samples,
        offset_m,
    } = *scene;
    let eye = Vec3::from(camera.eye);
    let basis = ViewGeometry::new(camera, size).basis();
    (0..size[0] * size[1])
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % size[0], i / size[0]);
            let dir = pixel_ray(basis, camera, size, x, y);
            let hit = bvh.closest(eye, dir, 0.0, f32::INFINITY)?;
            let point = eye + dir * hit.t;
            let [a, b, c] = bvh.triangle(hit.triangle);
            let mut geometric = (b - a).cross(c - a).normalize_or_zero();
            if geometric.dot(dir) > 0.0 {
                geometric = -geometric;
            }
            let [u, v] = hit.uv;
            let face = bvh.face(hit.triangle);
            let n = |k: usize| {
                mesh.normals
                    .get(face[k] as usize)
                    .map_or(geometric, |n| Vec3::from(*n))
            };
            let mut normal = (n(0) * (1.0 - u - v) + n(1) * u + n(2) * v).normalize_or_zero();
            if normal.dot(geometric) < 0.0 {
                normal = -normal;
            }
            let origin = point + geometric * offset_m;
            let (centre, radius_m) = light.sphere_from(point, far_m);
            let blocked = |to: Vec3| {
                let d = to - origin;
                let len = d.length();
                len > 0.0 && bvh.occluded(origin, d / len, 0.0, len)
            };
            let hard_lit = !blocked(centre);
            let soft_lit = if samples.is_empty() {
                0.0
            } else {
                samples
                    .iter()
                    .filter(|&&s| !blocked(centre + s * radius_m))
                    .count() as f32
                    / samples.len() as f32
            };
            Some(Sample {
                point,
                normal,
                hard_lit,
                soft_lit,
            })
        })
        .collect()
}
