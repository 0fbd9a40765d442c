//! A software splat renderer for the cut [`QsStream`] draws, as the QSplat viewer draws it:
//! each drawn node becomes a screen-aligned square (the viewer's GL point) or disc of its
//! projected diameter 2·r·F/z, z-buffered on the depth of its centre, Lambert-shaded from its
//! decoded normal by a headlight (a light at the eye), into an RGBA8 image on black.
//!
//! Reference quality only: no splat blending or ellipses; a splat is at least one pixel and at
//! most the viewport across (a splat larger than the screen gains nothing from more pixels).

use cas_protocol::view::ViewGeometry;
use glam::Vec3;

use super::model::QsModel;
use super::stream::{QsStream, QsUpdate, Splat};

/// The footprint of one splat.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SplatShape {
    /// Screen-aligned square, the 1.0 viewer's default (OpenGL points).
    #[default]
    Square,
    /// Round splat of the same diameter.
    Disc,
}

/// Light that reaches a surface facing away or edge-on, so silhouettes stay visible.
const AMBIENT: f32 = 0.1;
/// Albedo of a node without colour (a light grey, like the viewer's default material).
const GREY: [u8; 3] = [204, 204, 204];

/// An RGBA8 image with its depth buffer, row-major from the top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct SplatImage {
    pub width_px: u32,
    pub height_px: u32,
    pub pixels: Vec<[u8; 4]>,
    /// View depth of the splat drawn at each pixel; infinity where none is.
    pub depth: Vec<f32>,
}

impl SplatImage {
    fn blank(width_px: u32, height_px: u32) -> Self {
        let len = width_px as usize * height_px as usize;
        SplatImage {
            width_px,
            height_px,
            pixels: vec![[0, 0, 0, 255]; len],
            depth: vec![f32::INFINITY; len],
        }
    }

    /// Pixels some splat covers.
    pub fn covered_px(&self) -> usize {
        self.depth.iter().filter(|d| d.is_finite()).count()
    }

    /// [`Self::covered_px`] over all pixels.
    pub fn coverage(&self) -> f64 {
        self.covered_px() as f64 / self.depth.len().max(1) as f64
    }
}

/// Traverses `stream` for `view` (fetching what it needs) and renders the cut it draws.
pub fn render_view(
    stream: &mut QsStream<'_>,
    view: &ViewGeometry,
    threshold_px: f32,
    shape: SplatShape,
) -> (QsUpdate, SplatImage) {
    let mut splats = Vec::new();
    let update = stream.update_with(view, threshold_px, |s| splats.push(s));
    (update, draw_splats(stream.model(), view, &splats, shape))
}

/// Renders the given splats of `model`.
pub fn draw_splats(
    model: &QsModel,
    view: &ViewGeometry,
    splats: &[Splat],
    shape: SplatShape,
) -> SplatImage {
    let [w, h] = view.viewport_px();
    let (width_px, height_px) = (w as u32, h as u32);
    let mut image = SplatImage::blank(width_px, height_px);
    let [right, up, forward] = view.basis();
    let eye = view.eye();
    let focal_px = view.focal_px();
    let max_diameter_px = w.max(h);
    for s in splats {
        let Some(node) = model.nodes().get(s.node) else {
            continue;
        };
        let rel = node.center_vec() - eye;
        let z = forward.dot(rel);
        if !(z > 0.0) {
            continue;
        }
        let sx = 0.5 * w + focal_px * right.dot(rel) / z;
        let sy = 0.5 * h - focal_px * up.dot(rel) / z;
        let diameter_px = s.diameter_px.clamp(1.0, max_diameter_px);
        if !(sx.is_finite() && sy.is_finite() && diameter_px.is_finite()) {
            continue;
        }
        let color = shade(node.normal_vec(), -rel.normalize_or_zero(), node.color);
        fill(&mut image, [sx, sy], diameter_px, z, color, shape);
    }
    image
}

/// Lambert with the light at the eye: albedo × (ambient + (1 − ambient)·max(n·l, 0)).
fn shade(normal: Vec3, to_eye: Vec3, color: Option<[u8; 3]>) -> [u8; 4] {
    let lit = AMBIENT + (1.0 - AMBIENT) * normal.dot(to_eye).max(0.0);
    let albedo = color.unwrap_or(GREY);
    let c = albedo.map(|a| (f32::from(a) * lit).round().clamp(0.0, 255.0) as u8);
    [c[0], c[1], c[2], 255]
}

/// Covers the pixels whose centres fall in the splat (at least the one under its centre),
/// keeping the nearest depth.
fn fill(
    image: &mut SplatImage,
    [sx, sy]: [f32; 2],
    diameter_px: f32,
    z: f32,
    color: [u8; 4],
    shape: SplatShape,
) {
    let half = 0.5 * diameter_px;
    let (w, h) = (i64::from(image.width_px), i64::from(image.height_px));
    // Pixel i covers [i, i+1); its centre is inside the splat when i + 0.5 ∈ [s − half, s + half).
    let span = |s: f32, len: i64| {
        let lo = (s - half - 0.5).ceil() as i64;
        let hi = ((s + half - 0.5).ceil() as i64).max(lo + 1);
        (lo.max(0), hi.min(len))
    };
    let (x0, x1) = span(sx, w);
    let (y0, y1) = span(sy, h);
    let radius_sq = (half * half).max(0.5);
    for y in y0..y1 {
        for x in x0..x1 {
            if shape == SplatShape::Disc {
                let (dx, dy) = (x as f32 + 0.5 - sx, y as f32 + 0.5 - sy);
                if dx * dx + dy * dy > radius_sq {
                    continue;
                }
            }
            let i = (y * w + x) as usize;
            if let (Some(d), Some(p)) = (image.depth.get_mut(i), image.pixels.get_mut(i))
                && z < *d
            {
                *d = z;
                *p = color;
            }
        }
    }
}
