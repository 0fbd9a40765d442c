//! The full-resolution reference of a mesh: its triangles, z-buffered, with the input's vertex
//! normals interpolated per pixel and lit by the viewer's own shading function
//! (`cas_client::render::shading::shade`, the CPU twin of the shader), supersampled
//! `SUPERSAMPLE`² per pixel. Background stays transparent black, as in the viewer's read-back.

use cas_client::render::RenderedImage;
use cas_client::render::settings::Shading;
use cas_client::render::shading::shade;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use glam::{Vec3, Vec4Swizzles};

/// Samples per pixel along each axis.
pub const SUPERSAMPLE: u32 = 3;

/// A triangle mesh in model-local coordinates.
pub struct Mesh<'a> {
    pub positions: &'a [[f32; 3]],
    pub normals: &'a [[f32; 3]],
    pub faces: &'a [[u32; 3]],
    /// 0..1 albedo for every vertex (uniform grey without colour).
    pub albedo: &'a dyn Fn(usize) -> Vec3,
}

pub fn render_mesh(
    mesh: &Mesh,
    camera: &Camera,
    viewport_px: [u32; 2],
    s: &Shading,
) -> RenderedImage {
    let [w, h] = viewport_px.map(|v| v.max(1));
    let (sw, sh) = (w * SUPERSAMPLE, h * SUPERSAMPLE);
    let geometry = ViewGeometry::new(camera, [w, h]);
    let view = geometry.view_from_model();
    let clip_from_model = geometry.clip_from_view() * view;
    let mut depth = vec![f32::INFINITY; (sw * sh) as usize];
    let mut color = vec![Vec3::ZERO; (sw * sh) as usize];
    let mut covered = vec![false; (sw * sh) as usize];
    // Screen position (sample units, y down) and clip w of a vertex.
    let project = |i: u32| -> Option<(Vec3, f32)> {
        let p = Vec3::from(*mesh.positions.get(i as usize)?);
        let clip = clip_from_model * p.extend(1.0);
        if clip.w <= geometry.near() * 0.5 {
            return None;
        }
        let ndc = clip.xyz() / clip.w;
        Some((
            Vec3::new(
                (ndc.x * 0.5 + 0.5) * sw as f32,
                (0.5 - ndc.y * 0.5) * sh as f32,
                ndc.z,
            ),
            clip.w,
        ))
    };
    for face in mesh.faces {
        let (Some(a), Some(b), Some(c)) = (project(face[0]), project(face[1]), project(face[2]))
        else {
            continue;
        };
        let (pa, pb, pc) = (a.0, b.0, c.0);
        let area = (pb.x - pa.x) * (pc.y - pa.y) - (pb.y - pa.y) * (pc.x - pa.x);
        if !(area.abs() > 1e-12) {
            continue;
        }
        let x0 = pa.x.min(pb.x).min(pc.x).floor().max(0.0) as u32;
        let x1 = (pa.x.max(pb.x).max(pc.x).ceil() as i64).clamp(0, i64::from(sw)) as u32;
        let y0 = pa.y.min(pb.y).min(pc.y).floor().max(0.0) as u32;
        let y1 = (pa.y.max(pb.y).max(pc.y).ceil() as i64).clamp(0, i64::from(sh)) as u32;
        let vertex = |k: usize| {
            let i = face[k] as usize;
            let n = mesh.normals.get(i).map_or(Vec3::Z, |n| Vec3::from(*n));
            let p = mesh.positions.get(i).map_or(Vec3::ZERO, |p| Vec3::from(*p));
            (p, n, (mesh.albedo)(i))
        };
        let (va, vb, vc) = (vertex(0), vertex(1), vertex(2));
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let wa = ((pb.x - px) * (pc.y - py) - (pb.y - py) * (pc.x - px)) / area;
                let wb = ((pc.x - px) * (pa.y - py) - (pc.y - py) * (pa.x - px)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = wa * pa.z + wb * pb.z + wc * pc.z;
                let at = (y * sw + x) as usize;
                if !((0.0..=1.0).contains(&z) && z < depth[at]) {
                    continue;
                }
                // Perspective-correct attributes.
                let (ia, ib, ic) = (wa / a.1, wb / b.1, wc / c.1);
                let norm = ia + ib + ic;
                let lerp = |u: Vec3, v: Vec3, t: Vec3| (u * ia + v * ib + t * ic) / norm;
                let p = lerp(va.0, vb.0, vc.0);
                let n = lerp(va.1, vb.1, vc.1);
                let albedo = lerp(va.2, vb.2, vc.2);
                depth[at] = z;
                color[at] = shade(albedo, n, p, &view, s);
                covered[at] = true;
            }
        }
    }
    resolve([w, h], &color, &covered)
}

/// The supersampled buffers (`SUPERSAMPLE`² samples per pixel, row-major) averaged per pixel
/// over the black background, coverage as alpha, as MSAA resolves it.
pub(crate) fn resolve([w, h]: [u32; 2], color: &[Vec3], covered: &[bool]) -> RenderedImage {
    let sw = w * SUPERSAMPLE;
    let mut image = RenderedImage::new(w, h, [0, 0, 0, 0]);
    let to_u8 = |v: f32| (0.5 + 255.0 * v.clamp(0.0, 1.0)) as u8;
    let per_pixel = (SUPERSAMPLE * SUPERSAMPLE) as f32;
    for y in 0..h {
        for x in 0..w {
            let (mut sum, mut hits) = (Vec3::ZERO, 0u32);
            for sy in 0..SUPERSAMPLE {
                for sx in 0..SUPERSAMPLE {
                    let at = ((y * SUPERSAMPLE + sy) * sw + x * SUPERSAMPLE + sx) as usize;
                    if covered[at] {
                        sum += color[at];
                        hits += 1;
                    }
                }
            }
            if hits > 0 {
                // Coverage-weighted over the black background, as MSAA resolves it.
                let c = sum / per_pixel;
                let at = ((y * w + x) * 4) as usize;
                let alpha = (0.5 + 255.0 * hits as f32 / per_pixel) as u8;
                image.rgba[at..at + 4].copy_from_slice(&[
                    to_u8(c.x),
                    to_u8(c.y),
                    to_u8(c.z),
                    alpha,
                ]);
            }
        }
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square facing the camera at distance 2 with a 90° field of view covers the
    /// middle half of the window (its side spans half the image plane), lit straight on.
    #[test]
    fn a_square_facing_the_camera_covers_its_projection() {
        let positions = [
            [-0.5, -0.5, 0.0],
            [0.5, -0.5, 0.0],
            [0.5, 0.5, 0.0],
            [-0.5, 0.5, 0.0],
        ];
        let normals = [[0.0, 0.0, 1.0]; 4];
        let faces = [[0, 1, 2], [0, 2, 3]];
        let grey = |_: usize| Vec3::splat(0.5);
        let mesh = Mesh {
            positions: &positions,
            normals: &normals,
            faces: &faces,
            albedo: &grey,
        };
        let camera = Camera {
            eye: [0.0, 0.0, 1.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y_rad: std::f32::consts::FRAC_PI_2,
            near: 0.01,
            far: 10.0,
        };
        let image = render_mesh(&mesh, &camera, [64, 64], &Shading::default());
        // Distance 1, half-height of the view tan(45°) = 1: the square's half side 0.5 is a
        // quarter of the window on each side of the centre, so 32×32 pixels.
        assert_eq!(image.covered_pixels(), 32 * 32);
        assert_eq!(image.pixel(0, 0), [0, 0, 0, 0]);
        let centre = image.pixel(32, 32);
        let expected = shade(
            Vec3::splat(0.5),
            Vec3::Z,
            Vec3::ZERO,
            &ViewGeometry::new(&camera, [64, 64]).view_from_model(),
            &Shading::default(),
        );
        assert_eq!(centre[3], 255);
        assert!(
            (f32::from(centre[0]) / 255.0 - expected.x).abs() < 0.01,
            "{centre:?}"
        );
        // Edge pixels of the square are fully covered (its edges lie on pixel boundaries).
        assert_eq!(image.pixel(16, 16)[3], 255);
        assert_eq!(image.pixel(15, 16)[3], 0);
    }
}
