//! The full-resolution reference of a point cloud (the COPC comparison): every input
//! point drawn as a disc in its tangent plane (the import's normal: the file's, or kNN PCA)
//! whose radius is the distance to its [`DISC_NEIGHBOURS`]-th nearest neighbour, at most
//! [`MAX_RADIUS_OVER_MEDIAN`] times the median of those (an isolated outlier would otherwise
//! be drawn as a disc reaching its far neighbours), z-buffered by
//! exact ray–disc intersection per sample, supersampled `mesh::SUPERSAMPLE`² per pixel. Scans
//! are compared unlit (their colours as they are): a COPC viewer draws them so, and the
//! scans' normals are estimates, so lighting would measure the normal estimate rather than
//! what each system streams.

use std::num::NonZero;

use cas_client::render::RenderedImage;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use glam::{Vec3, Vec4, Vec4Swizzles};
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use rayon::prelude::*;

use super::mesh::{SUPERSAMPLE, resolve};

/// The disc radius is the distance to this neighbour (the point itself not counted).
pub const DISC_NEIGHBOURS: usize = 8;
/// Disc radii are capped at this multiple of their median.
pub const MAX_RADIUS_OVER_MEDIAN: f32 = 3.0;

/// Discs of a point cloud, ready to draw.
pub struct Discs {
    centres: Vec<Vec3>,
    normals: Vec<Vec3>,
    radii: Vec<f32>,
    colors: Vec<Vec3>,
}

impl Discs {
    /// `positions`, `normals` (one per point; a missing one faces the eye) and 0..1 colours
    /// (one per point, or none for grey).
    pub fn new(positions: &[[f32; 3]], normals: &[[f32; 3]], colors: &[Vec3]) -> Discs {
        let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(positions);
        // The point itself is its own nearest neighbour.
        let k = NonZero::new((DISC_NEIGHBOURS + 1).min(positions.len()))
            .unwrap_or(NonZero::<usize>::MIN);
        let mut radii: Vec<f32> = positions
            .par_iter()
            .map(|p| {
                let hits = tree.nearest_n::<SquaredEuclidean>(p, k);
                hits.last().map_or(0.0, |h| h.distance.sqrt())
            })
            .collect();
        let mut sorted = radii.clone();
        let mid = sorted.len() / 2;
        if !sorted.is_empty() {
            let (_, median, _) = sorted.select_nth_unstable_by(mid, f32::total_cmp);
            let cap = MAX_RADIUS_OVER_MEDIAN * *median;
            radii.par_iter_mut().for_each(|r| *r = r.min(cap));
        }
        Discs {
            centres: positions.iter().map(|p| Vec3::from(*p)).collect(),
            normals: (0..positions.len())
                .map(|i| normals.get(i).map_or(Vec3::ZERO, |n| Vec3::from(*n)))
                .collect(),
            radii,
            colors: (0..positions.len())
                .map(|i| {
                    colors
                        .get(i)
                        .copied()
                        .unwrap_or(Vec3::splat(cas_protocol::generate::NO_COLOR_GREY))
                })
                .collect(),
        }
    }

    /// The discs seen by `camera`, unlit.
    pub fn render(&self, camera: &Camera, viewport_px: [u32; 2]) -> RenderedImage {
        let [w, h] = viewport_px.map(|v| v.max(1));
        let (sw, sh) = (w * SUPERSAMPLE, h * SUPERSAMPLE);
        let geometry = ViewGeometry::new(camera, [w, h]);
        let clip_from_model = geometry.clip_from_view() * geometry.view_from_model();
        let model_from_clip = clip_from_model.inverse();
        let eye = geometry.eye();
        let mut depth = vec![f32::INFINITY; (sw * sh) as usize];
        let mut color = vec![Vec3::ZERO; (sw * sh) as usize];
        let mut covered = vec![false; (sw * sh) as usize];
        // The ray of a sample centre, as a model-space direction from the eye.
        let ray = |sx: f32, sy: f32| -> Vec3 {
            let ndc = Vec4::new(
                sx / sw as f32 * 2.0 - 1.0,
                1.0 - sy / sh as f32 * 2.0,
                0.5,
                1.0,
            );
            let p = model_from_clip * ndc;
            (p.xyz() / p.w - eye).normalize_or_zero()
        };
        for i in 0..self.centres.len() {
            let (c, r) = (self.centres[i], self.radii[i]);
            let clip = clip_from_model * c.extend(1.0);
            if !(clip.w > geometry.near() && r > 0.0) {
                continue;
            }
            let ndc = clip.xyz() / clip.w;
            let (cx, cy) = (
                (ndc.x * 0.5 + 0.5) * sw as f32,
                (0.5 - ndc.y * 0.5) * sh as f32,
            );
            // The disc lies inside its bounding sphere, whose projection is within this
            // radius (samples per unit at the centre's depth, widened for the sphere's depth).
            let reach = r * geometry.focal_px() * SUPERSAMPLE as f32
                / (clip.w - r).max(geometry.near())
                + 1.0;
            let x0 = (cx - reach).floor().max(0.0) as u32;
            let x1 = ((cx + reach).ceil() as i64).clamp(0, i64::from(sw)) as u32;
            let y0 = (cy - reach).floor().max(0.0) as u32;
            let y1 = ((cy + reach).ceil() as i64).clamp(0, i64::from(sh)) as u32;
            let mut n = self.normals[i];
            if n == Vec3::ZERO {
                n = (eye - c).normalize_or_zero();
            }
            for y in y0..y1 {
                for x in x0..x1 {
                    let d = ray(x as f32 + 0.5, y as f32 + 0.5);
                    let denom = n.dot(d);
                    if denom.abs() < 1e-6 {
                        continue;
                    }
                    let t = n.dot(c - eye) / denom;
                    if !(t > 0.0) || (eye + d * t - c).length_squared() > r * r {
                        continue;
                    }
                    let at = (y * sw + x) as usize;
                    if t < depth[at] {
                        depth[at] = t;
                        color[at] = self.colors[i];
                        covered[at] = true;
                    }
                }
            }
        }
        resolve([w, h], &color, &covered)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense grid of discs facing the camera covers its square and nothing around it, in its
    /// own colour, unlit.
    #[test]
    fn a_grid_of_discs_covers_its_square() {
        let mut positions = Vec::new();
        for i in 0..41 {
            for j in 0..41 {
                positions.push([i as f32 / 40.0 - 0.5, j as f32 / 40.0 - 0.5, 0.0]);
            }
        }
        let normals = vec![[0.0, 0.0, 1.0]; positions.len()];
        let colors = vec![Vec3::new(1.0, 0.5, 0.0); positions.len()];
        let discs = Discs::new(&positions, &normals, &colors);
        let camera = Camera {
            eye: [0.0, 0.0, 1.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y_rad: std::f32::consts::FRAC_PI_2,
            near: 0.01,
            far: 10.0,
        };
        let image = discs.render(&camera, [64, 64]);
        // The grid spans the middle half of the window (32 px) plus a disc radius each side.
        let covered = image.covered_pixels();
        assert!((32 * 32..=38 * 38).contains(&covered), "{covered}");
        assert_eq!(image.pixel(2, 2), [0, 0, 0, 0]);
        assert_eq!(image.pixel(32, 32), [255, 128, 0, 255]);
    }
}
