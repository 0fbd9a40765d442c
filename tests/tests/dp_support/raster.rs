//! The reference: the original surface as triangles with smooth vertex normals, rasterised
//! with a z-buffer at the same sample positions as the renderers (4× MSAA pattern) and
//! shaded per pixel with the renderer's own Blinn–Phong (`cas_client::render::dp::shade_pixel`)
//! from the perspective-correct interpolated normal. Independent of the DP code paths except
//! for that shading function, so "shaded the same way" holds by construction.

use cas_client::render::RenderedImage;
use cas_client::render::dp::{DpShading, DpView, shade_pixel};
use cas_protocol::msg::Camera;
use cas_server::dp::PatchSet;
use cas_server::dp::orient::orient_patches;
use cas_server::import::PointCloud;
use glam::{Vec3, Vec4Swizzles};

/// Triangles with a unit normal per vertex.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// A mesh's triangles with area-weighted vertex normals.
pub fn mesh_of_cloud(cloud: &PointCloud) -> TriMesh {
    let positions: Vec<Vec3> = cloud.positions.iter().map(|p| Vec3::from(*p)).collect();
    let triangles = cloud.faces.clone().unwrap_or_default();
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for t in &triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let weighted = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += weighted;
        }
    }
    let normals = normals.into_iter().map(|n| n.normalize_or_zero()).collect();
    TriMesh {
        positions,
        normals,
        triangles,
    }
}

/// Every patch (oriented as the DP builder orients them) on a `(tess + 1)²` grid of exact
/// surface points and normals.
pub fn tessellate_patches(set: &PatchSet, tess: u32) -> TriMesh {
    let (oriented, _) = orient_patches(set);
    let mut mesh = TriMesh::default();
    let side = tess + 1;
    for patch in &oriented.patches {
        let base = mesh.positions.len() as u32;
        for j in 0..side {
            for i in 0..side {
                let (u, v) = (
                    f64::from(i) / f64::from(tess),
                    f64::from(j) / f64::from(tess),
                );
                mesh.positions.push(patch.position(u, v).as_vec3());
                let normal = patch
                    .principal_at(u, v, 1e-12)
                    .map_or(Vec3::ZERO, |p| p.normal.as_vec3());
                mesh.normals.push(normal);
            }
        }
        for j in 0..tess {
            for i in 0..tess {
                let at = |i: u32, j: u32| base + j * side + i;
                mesh.triangles
                    .push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                mesh.triangles
                    .push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
    }
    mesh
}

const MSAA4: [[f32; 2]; 4] = [
    [0.375, 0.125],
    [0.875, 0.375],
    [0.125, 0.625],
    [0.625, 0.875],
];
const CENTRE: [[f32; 2]; 1] = [[0.5, 0.5]];

/// What the reference writes per pixel.
#[derive(Clone, Copy, Debug)]
pub enum RefOutput<'a> {
    /// Lit with the renderer's shading, 4 samples per pixel.
    Shaded(&'a DpShading),
    /// The model-space normal as `n * 0.5 + 0.5` (as `DpOutput::Normals`), one sample at
    /// the pixel centre (as a single-sample render).
    Normals,
}

#[derive(Clone, Copy)]
struct Vertex {
    x: f32,
    y: f32,
    z: f32,
    inv_w: f32,
    normal_w: Vec3,
    pos_w: Vec3,
}

fn edge(a: &Vertex, b: &Vertex, x: f32, y: f32) -> f32 {
    (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x)
}

/// The mesh seen by `camera`, shaded with `shading` (4 samples per pixel) over a
/// transparent black background.
pub fn rasterize(
    mesh: &TriMesh,
    camera: &Camera,
    size: [u32; 2],
    shading: &DpShading,
) -> RenderedImage {
    rasterize_as(mesh, camera, size, RefOutput::Shaded(shading))
}

/// The mesh seen by `camera` as `output` says.
pub fn rasterize_as(
    mesh: &TriMesh,
    camera: &Camera,
    size: [u32; 2],
    output: RefOutput<'_>,
) -> RenderedImage {
    let offsets: &[[f32; 2]] = match output {
        RefOutput::Shaded(_) => &MSAA4,
        RefOutput::Normals => &CENTRE,
    };
    let n = offsets.len();
    let [w, h] = size;
    let (width, height) = (w as usize, h as usize);
    let view = DpView::new(camera, size);
    let project = |i: u32| -> Option<Vertex> {
        let p = mesh.positions[i as usize];
        let clip = view.clip_from_model * p.extend(1.0);
        if !(clip.w > 1e-9) {
            return None;
        }
        let inv_w = 1.0 / clip.w;
        let ndc = clip.xyz() * inv_w;
        Some(Vertex {
            x: (ndc.x + 1.0) * 0.5 * w as f32,
            y: (1.0 - ndc.y) * 0.5 * h as f32,
            z: ndc.z,
            inv_w,
            normal_w: mesh.normals[i as usize] * inv_w,
            pos_w: view.view_from_model.transform_point3(p) * inv_w,
        })
    };
    let vertices: Vec<Option<Vertex>> = (0..mesh.positions.len() as u32).map(project).collect();
    let mut color = vec![[0u8; 4]; width * height * n];
    let mut depth = vec![f32::INFINITY; color.len()];
    for tri in &mesh.triangles {
        let [Some(a), Some(b), Some(c)] = tri.map(|i| vertices[i as usize]) else {
            continue;
        };
        let area = edge(&a, &b, c.x, c.y);
        if !(area.abs() > 1e-12) {
            continue;
        }
        let bary = |x: f32, y: f32| {
            let b0 = edge(&b, &c, x, y) / area;
            let b1 = edge(&c, &a, x, y) / area;
            [b0, b1, 1.0 - b0 - b1]
        };
        let x0 = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
        let x1 = (a.x.max(b.x).max(c.x).ceil().max(0.0) as usize).min(width);
        let y0 = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
        let y1 = (a.y.max(b.y).max(c.y).ceil().max(0.0) as usize).min(height);
        for py in y0..y1 {
            for px in x0..x1 {
                let mut rgba = None;
                for (k, [ox, oy]) in offsets.iter().enumerate() {
                    let s = bary(px as f32 + ox, py as f32 + oy);
                    if s[0] < 0.0 || s[1] < 0.0 || s[2] < 0.0 {
                        continue;
                    }
                    let z = s[0] * a.z + s[1] * b.z + s[2] * c.z;
                    let i = (py * width + px) * n + k;
                    if !(0.0..=1.0).contains(&z) || z >= depth[i] {
                        continue;
                    }
                    let value = *rgba.get_or_insert_with(|| {
                        let t = bary(px as f32 + 0.5, py as f32 + 0.5);
                        let inv_w = t[0] * a.inv_w + t[1] * b.inv_w + t[2] * c.inv_w;
                        let normal =
                            (a.normal_w * t[0] + b.normal_w * t[1] + c.normal_w * t[2]) / inv_w;
                        let p = (a.pos_w * t[0] + b.pos_w * t[1] + c.pos_w * t[2]) / inv_w;
                        let to_u8 = |v: f32| (0.5 + 255.0 * v.clamp(0.0, 1.0)) as u8;
                        let c = match output {
                            RefOutput::Shaded(shading) => shade_pixel(
                                shading.albedo,
                                view.view_from_model.transform_vector3(normal),
                                p,
                                shading,
                            ),
                            RefOutput::Normals => {
                                normal.normalize_or_zero() * 0.5 + Vec3::splat(0.5)
                            }
                        };
                        [to_u8(c.x), to_u8(c.y), to_u8(c.z), 255]
                    });
                    depth[i] = z;
                    color[i] = value;
                }
            }
        }
    }
    let mut image = RenderedImage::new(w, h, [0, 0, 0, 0]);
    for (pixel, samples) in image.rgba.chunks_exact_mut(4).zip(color.chunks_exact(n)) {
        for ch in 0..4 {
            let sum: u32 = samples.iter().map(|s| u32::from(s[ch])).sum();
            pixel[ch] = ((sum + n as u32 / 2) / n as u32) as u8;
        }
    }
    image
}
