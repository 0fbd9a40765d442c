//! The DP renderer without any GPU: each slot's quad (the same [`primitive_quad`] the vertex
//! shader computes) is projected, split into the strip's two triangles and rasterised with a
//! z-buffer at the hardware's sample positions (pixel centre, or the standard 4× MSAA
//! pattern). As on the GPU, a pixel runs the fragment function once per primitive at its
//! centre — varyings interpolated perspective-correctly, eq. 5.3 and the shading evaluated
//! there — and writes the result to the samples the triangle covers and whose depth passes.
//! Rows are split into bands rasterised in parallel (rayon), each band drawing the quads
//! binned to it in slot order, so the image is deterministic.
//!
//! Quads with a corner behind the eye's plane (w ≤ 0) are skipped instead of clipped: DPs are
//! small, and the GPU would clip such a quad at the near plane anyway.

use web_time::Instant;

use cas_protocol::dp::DpNode;
use cas_protocol::msg::Camera;
use glam::{Vec2, Vec3, Vec4Swizzles};
use rayon::prelude::*;

use super::geometry::{DpView, fragment_rgba, primitive_quad};
use super::store::{DpStore, DpStoreError};
use super::{DpFrameStats, DpRenderSettings};
use crate::render::image::RenderedImage;

const BAND_ROWS: usize = 8;

#[derive(Clone, Copy, Debug)]
struct ScreenVertex {
    /// Pixels (y down), NDC depth 0..1.
    x: f32,
    y: f32,
    z: f32,
    inv_w: f32,
    /// Varyings divided by w, for perspective-correct interpolation.
    uv_w: Vec2,
    pos_w: Vec3,
}

#[derive(Clone, Copy, Debug)]
struct ScreenQuad {
    slot: u32,
    v: [ScreenVertex; 4],
}

fn to_u8(v: f32) -> u8 {
    (0.5 + 255.0 * v.clamp(0.0, 1.0)) as u8
}

/// Sample positions inside a pixel: the centre, or the standard 4× pattern.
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

fn project(
    store: &DpStore,
    view: &DpView,
    size: [u32; 2],
    settings: &DpRenderSettings,
) -> Vec<ScreenQuad> {
    let [w, h] = size.map(|v| v as f32);
    store
        .records()
        .par_iter()
        .enumerate()
        .filter_map(|(slot, d)| {
            let quad = primitive_quad(d, settings.primitive, view, settings.backface_cull)?;
            let mut v = [None; 4];
            for (k, out) in v.iter_mut().enumerate() {
                let p = quad.positions[k];
                let clip = view.clip_from_model * p.extend(1.0);
                if clip.w.is_nan() || clip.w <= 1e-9 {
                    return None;
                }
                let inv_w = 1.0 / clip.w;
                let ndc = clip.xyz() * inv_w;
                *out = Some(ScreenVertex {
                    x: (ndc.x + 1.0) * 0.5 * w,
                    y: (1.0 - ndc.y) * 0.5 * h,
                    z: ndc.z,
                    inv_w,
                    uv_w: quad.uv[k] * inv_w,
                    pos_w: view.view_from_model.transform_point3(p) * inv_w,
                });
            }
            let [Some(a), Some(b), Some(c), Some(e)] = v else {
                return None;
            };
            Some(ScreenQuad {
                slot: slot as u32,
                v: [a, b, c, e],
            })
        })
        .collect()
}

fn edge(a: &ScreenVertex, b: &ScreenVertex, x: f32, y: f32) -> f32 {
    (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x)
}

/// One band's colour and depth samples and what it needs to draw.
struct Band<'a> {
    rows: std::ops::Range<usize>,
    width: usize,
    color: &'a mut [[u8; 4]],
    depth: &'a mut [f32],
    offsets: &'static [[f32; 2]],
}

impl Band<'_> {
    fn triangle(
        &mut self,
        t: [&ScreenVertex; 3],
        fragment: &mut dyn FnMut(Vec2, Vec3) -> Option<[u8; 4]>,
    ) {
        let area = edge(t[0], t[1], t[2].x, t[2].y);
        if area.abs() < 1e-12 || area.is_nan() {
            return;
        }
        let (min_x, max_x) = (
            t[0].x.min(t[1].x).min(t[2].x),
            t[0].x.max(t[1].x).max(t[2].x),
        );
        let (min_y, max_y) = (
            t[0].y.min(t[1].y).min(t[2].y),
            t[0].y.max(t[1].y).max(t[2].y),
        );
        let x0 = min_x.floor().max(0.0) as usize;
        let x1 = (max_x.ceil().max(0.0) as usize).min(self.width);
        let y0 = (min_y.floor().max(0.0) as usize).max(self.rows.start);
        let y1 = (max_y.ceil().max(0.0) as usize).min(self.rows.end);
        let bary = |x: f32, y: f32| {
            let b0 = edge(t[1], t[2], x, y) / area;
            let b1 = edge(t[2], t[0], x, y) / area;
            [b0, b1, 1.0 - b0 - b1]
        };
        let n = self.offsets.len();
        for py in y0..y1 {
            for px in x0..x1 {
                let mut frag: Option<Option<[u8; 4]>> = None;
                for (k, [ox, oy]) in self.offsets.iter().enumerate() {
                    let b = bary(px as f32 + ox, py as f32 + oy);
                    if b[0] < 0.0 || b[1] < 0.0 || b[2] < 0.0 {
                        continue;
                    }
                    let z = b[0] * t[0].z + b[1] * t[1].z + b[2] * t[2].z;
                    let i = ((py - self.rows.start) * self.width + px) * n + k;
                    if !(0.0..=1.0).contains(&z) || z >= self.depth[i] {
                        continue;
                    }
                    let rgba = *frag.get_or_insert_with(|| {
                        let c = bary(px as f32 + 0.5, py as f32 + 0.5);
                        let inv_w = c[0] * t[0].inv_w + c[1] * t[1].inv_w + c[2] * t[2].inv_w;
                        let uv = (t[0].uv_w * c[0] + t[1].uv_w * c[1] + t[2].uv_w * c[2]) / inv_w;
                        let pos =
                            (t[0].pos_w * c[0] + t[1].pos_w * c[1] + t[2].pos_w * c[2]) / inv_w;
                        fragment(uv, pos)
                    });
                    let Some(rgba) = rgba else { break };
                    self.depth[i] = z;
                    self.color[i] = rgba;
                }
            }
        }
    }
}

/// A DP renderer with its own store and no device.
#[derive(Debug)]
pub struct DpSoftwareRenderer {
    store: DpStore,
    /// Coverage samples per pixel (1 or 4), as the GPU path's MSAA.
    pub samples: u32,
}

impl Default for DpSoftwareRenderer {
    fn default() -> Self {
        DpSoftwareRenderer {
            store: DpStore::new(),
            samples: 4,
        }
    }
}

impl DpSoftwareRenderer {
    /// `samples` coverage samples per pixel (1, or 4 for the MSAA pattern).
    pub fn new(samples: u32) -> Self {
        DpSoftwareRenderer {
            store: DpStore::new(),
            samples: if samples >= 4 { 4 } else { 1 },
        }
    }

    pub fn dps(&mut self) -> &mut DpStore {
        &mut self.store
    }

    pub fn store(&self) -> &DpStore {
        &self.store
    }

    pub fn set_dps(
        &mut self,
        dps: &[DpNode],
        colors: Option<&[[u8; 3]]>,
    ) -> Result<(), DpStoreError> {
        self.store.set_dps(dps, colors)
    }

    /// The frame and its statistics.
    pub fn render(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &DpRenderSettings,
    ) -> (RenderedImage, DpFrameStats) {
        let start = Instant::now();
        // The dirty list only matters to GPU mirrors.
        self.store.take_dirty();
        let [w, h] = viewport_px.map(|v| v.max(1));
        let (width, height) = (w as usize, h as usize);
        let view = DpView::new(camera, [w, h]);
        let quads = project(&self.store, &view, [w, h], settings);
        let bands = height.div_ceil(BAND_ROWS);
        let mut binned: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (q, quad) in quads.iter().enumerate() {
            let (lo, hi) = quad
                .v
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, u), v| {
                    (l.min(v.y), u.max(v.y))
                });
            if hi < 0.0 || lo >= h as f32 || !(lo <= hi) {
                continue;
            }
            let first = (lo.max(0.0) as usize / BAND_ROWS).min(bands - 1);
            let last = (hi.min(h as f32 - 1.0).max(0.0) as usize / BAND_ROWS).min(bands - 1);
            for band in &mut binned[first..=last] {
                band.push(q as u32);
            }
        }
        let offsets = sample_offsets(self.samples);
        let n = offsets.len();
        let bg = settings.background.map(to_u8);
        let mut color = vec![bg; width * height * n];
        let mut depth = vec![f32::INFINITY; color.len()];
        let records = self.store.records();
        color
            .par_chunks_mut(width * BAND_ROWS * n)
            .zip(depth.par_chunks_mut(width * BAND_ROWS * n))
            .zip(binned.par_iter())
            .enumerate()
            .for_each(|(b, ((color, depth), list))| {
                let mut band = Band {
                    rows: b * BAND_ROWS..((b + 1) * BAND_ROWS).min(height),
                    width,
                    color,
                    depth,
                    offsets,
                };
                for &q in list {
                    let quad = &quads[q as usize];
                    let d = &records[quad.slot as usize];
                    let mut fragment = |uv: Vec2, pos: Vec3| {
                        fragment_rgba(d, quad.slot, uv, pos, &view, settings)
                            .map(|c| c.to_array().map(to_u8))
                    };
                    let v = &quad.v;
                    band.triangle([&v[0], &v[1], &v[2]], &mut fragment);
                    band.triangle([&v[2], &v[1], &v[3]], &mut fragment);
                }
            });
        let mut image = RenderedImage::new(w, h, bg);
        for (pixel, samples) in image.rgba.chunks_exact_mut(4).zip(color.chunks_exact(n)) {
            for c in 0..4 {
                let sum: u32 = samples.iter().map(|s| u32::from(s[c])).sum();
                pixel[c] = ((sum + n as u32 / 2) / n as u32) as u8;
            }
        }
        let stats = DpFrameStats {
            dps: self.store.len() as u64,
            drawn: quads.len() as u64,
            uploaded_bytes: 0,
            frame_ms: start.elapsed().as_secs_f64() * 1e3,
        };
        (image, stats)
    }
}
