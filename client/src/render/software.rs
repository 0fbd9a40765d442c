//! The pure software renderer (the thesis' PDA client, §5.2.3): no GPU adapter at all. Points
//! are generated on the CPU exactly as for the GPU upload path, shaded by the CPU twin of the
//! shader, and splatted as `point_size_px` squares (times the point's size scale, above 1 for
//! nodes past 4 px on screen) into a z-buffer with the hardware's 4× MSAA sample pattern (a
//! sample is covered when it lies inside the square), then resolved.
//! Node means are supported too; the other inspection views fall back to points.

use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_shaders::types::unpack_point_scale;
use glam::{Vec3, Vec4Swizzles};
use rayon::prelude::*;

use super::cpu_gen::generate_gpu_points;
use super::image::RenderedImage;
use super::node_store::NodeStore;
use super::settings::{RenderMode, RenderSettings};
use super::shading::shade_visible;

/// A point ready to splat: model-space position, final RGBA and size relative to the
/// splatter's `size_px`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Splat {
    pub position: Vec3,
    pub rgba: [u8; 4],
    /// Multiplies `size_px` (the node's point-size scale; 1 for the base size).
    pub scale: f32,
}

fn unpack(c: u32) -> Vec3 {
    Vec3::new(
        (c & 255) as f32,
        ((c >> 8) & 255) as f32,
        ((c >> 16) & 255) as f32,
    ) / 255.0
}

fn to_u8(v: f32) -> u8 {
    (0.5 + 255.0 * v.clamp(0.0, 1.0)) as u8
}

/// Sample positions inside a pixel: the centre, or the standard 4× MSAA pattern (as
/// Vulkan and D3D place them), so software and hardware cover the same pixels.
fn sample_offsets(samples: u32) -> &'static [[f32; 2]] {
    if samples >= 4 {
        &[
            [0.375, 0.125],
            [0.875, 0.375],
            [0.125, 0.625],
            [0.625, 0.875],
        ]
    } else {
        &[[0.5, 0.5]]
    }
}

/// Z-buffered squares of `size_px` × each splat's scale for `splats` seen by `camera`, over `background`, with
/// `samples` (1 or 4) coverage samples per pixel resolved by averaging.
pub fn splat_points(
    splats: &[Splat],
    camera: &Camera,
    viewport_px: [u32; 2],
    size_px: f32,
    background: [u8; 4],
    samples: u32,
) -> RenderedImage {
    let [w, h] = viewport_px.map(|v| v.max(1));
    let geometry = ViewGeometry::new(camera, [w, h]);
    let clip_from_model = geometry.clip_from_view() * geometry.view_from_model();
    let offsets = sample_offsets(samples);
    let n = offsets.len();
    let mut color = vec![background; w as usize * h as usize * n];
    let mut depth = vec![f32::INFINITY; color.len()];
    for s in splats {
        let half = size_px * s.scale * 0.5;
        let clip = clip_from_model * s.position.extend(1.0);
        if clip.w.is_nan() || clip.w <= 0.0 {
            continue;
        }
        let ndc = clip.xyz() / clip.w;
        if !(0.0..=1.0).contains(&ndc.z) {
            continue;
        }
        let x = (ndc.x + 1.0) * 0.5 * w as f32;
        let y = (1.0 - ndc.y) * 0.5 * h as f32;
        let x0 = (x - half - 1.0).floor().max(0.0) as u32;
        let x1 = ((x + half).ceil().max(0.0) as u32).min(w);
        let y0 = (y - half - 1.0).floor().max(0.0) as u32;
        let y1 = ((y + half).ceil().max(0.0) as u32).min(h);
        for py in y0..y1 {
            for px in x0..x1 {
                for (k, [ox, oy]) in offsets.iter().enumerate() {
                    // A sample is covered when it lies in [x - half, x + half).
                    let (sx, sy) = (px as f32 + ox, py as f32 + oy);
                    if sx < x - half || sx >= x + half || sy < y - half || sy >= y + half {
                        continue;
                    }
                    let i = (py as usize * w as usize + px as usize) * n + k;
                    if ndc.z < depth[i] {
                        depth[i] = ndc.z;
                        color[i] = s.rgba;
                    }
                }
            }
        }
    }
    let mut image = RenderedImage::new(w, h, background);
    for (pixel, samples) in image.rgba.chunks_exact_mut(4).zip(color.chunks_exact(n)) {
        for c in 0..4 {
            let sum: u32 = samples.iter().map(|s| u32::from(s[c])).sum();
            pixel[c] = ((sum + n as u32 / 2) / n as u32) as u8;
        }
    }
    image
}

/// A renderer with its own node store and no device.
#[derive(Debug)]
pub struct SoftwareRenderer {
    store: NodeStore,
    /// Coverage samples per pixel (1 or 4), as the GPU path's MSAA.
    pub samples: u32,
}

impl Default for SoftwareRenderer {
    fn default() -> Self {
        SoftwareRenderer {
            store: NodeStore::new(),
            samples: 4,
        }
    }
}

impl SoftwareRenderer {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn nodes(&mut self) -> &mut NodeStore {
        &mut self.store
    }

    pub fn store(&self) -> &NodeStore {
        &self.store
    }

    /// The frame and the number of points splatted.
    pub fn render(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) -> (RenderedImage, u64) {
        // The dirty list only matters to GPU mirrors.
        self.store.take_dirty();
        let geometry = ViewGeometry::new(camera, viewport_px.map(|v| v.max(1)));
        let view = geometry.view_from_model();
        let shading = settings.shading;
        let splats: Vec<Splat> = if settings.mode == RenderMode::NodeMeans {
            self.store
                .iter()
                .filter(|(_, s)| super::cpu_gen::node_draw(&geometry, s, settings).is_some())
                .map(|(_, s)| {
                    let albedo = s
                        .node
                        .color
                        .map_or(Vec3::splat(cas_protocol::generate::NO_COLOR_GREY), |c| {
                            c.mu_c.clamp(Vec3::ZERO, Vec3::ONE)
                        });
                    let c = shade_visible(
                        albedo,
                        s.node.frame_n[2],
                        s.node.mu_p,
                        &view,
                        &shading,
                        s.gpu.visibility,
                    );
                    Splat {
                        position: s.node.mu_p,
                        rgba: [to_u8(c.x), to_u8(c.y), to_u8(c.z), 255],
                        scale: 1.0,
                    }
                })
                .collect()
        } else {
            generate_gpu_points(&self.store, camera, viewport_px, settings)
                .par_iter()
                .map(|p| {
                    let position = Vec3::from(p.position);
                    let visibility = self.store.get(p.slot).map_or(1.0, |s| s.gpu.visibility);
                    let c = shade_visible(
                        unpack(p.color),
                        Vec3::from(p.normal),
                        position,
                        &view,
                        &shading,
                        visibility,
                    );
                    Splat {
                        position,
                        rgba: [to_u8(c.x), to_u8(c.y), to_u8(c.z), 255],
                        scale: unpack_point_scale(p.color),
                    }
                })
                .collect()
        };
        let bg = settings.background.map(to_u8);
        let image = splat_points(
            &splats,
            camera,
            viewport_px,
            settings.point_size_px,
            bg,
            self.samples,
        );
        (image, splats.len() as u64)
    }

    /// The same points, each drawn as its node's light visibility in grey (0 shadowed … 255
    /// lit) over a transparent background, one sample per pixel: what `shadowed_fraction`
    /// counts.
    pub fn visibility_image(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) -> RenderedImage {
        let splats: Vec<Splat> = generate_gpu_points(&self.store, camera, viewport_px, settings)
            .iter()
            .map(|p| {
                let v = self.store.get(p.slot).map_or(1.0, |s| s.gpu.visibility);
                let g = to_u8(v);
                Splat {
                    position: Vec3::from(p.position),
                    rgba: [g, g, g, 255],
                    scale: unpack_point_scale(p.color),
                }
            })
            .collect();
        splat_points(
            &splats,
            camera,
            viewport_px,
            settings.point_size_px,
            [0, 0, 0, 0],
            1,
        )
    }
}

/// The share of an image's covered pixels (alpha > 0) whose grey is below ½: of a
/// [`SoftwareRenderer::visibility_image`], the covered pixels in shadow.
pub fn shadowed_fraction(image: &RenderedImage) -> f64 {
    let (mut covered, mut dark) = (0u64, 0u64);
    for p in image.rgba.chunks_exact(4) {
        if p[3] > 0 {
            covered += 1;
            dark += u64::from(p[0] < 128);
        }
    }
    if covered == 0 {
        0.0
    } else {
        dark as f64 / covered as f64
    }
}
