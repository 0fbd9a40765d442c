//! Rendering differential points (thesis §5.1) and the context-blind splatting primitives of
//! §6.1 they are compared with, on the GPU ([`DpRenderer`], WGSL `dp.wgsl`) and in software
//! ([`DpSoftwareRenderer`]), from one slot store ([`DpStore`]) the streaming session can
//! update DP by DP.
//!
//! # What is drawn
//!
//! A DP p is drawn as its rectangle r_p = x_p + [−a, a] û_p × [−b, b] v̂_p: a real quad at its
//! true depth, z-buffered, no blending. Each fragment gets its (u, v) on r_p (interpolated
//! perspective-correctly, so exact on the plane) and evaluates the normal of eq. 5.3 there
//! (the contract of `cas_protocol::dp`); modern GPUs need no normal-map textures for it, as
//! §5.1 notes. Shading is Blinn–Phong per pixel with per-pixel light and half vectors for up
//! to [`MAX_LIGHTS`] lights (directional or point; a point light at the view origin is a head
//! light). This replaces the linearised light/half-vector distributions of eq. 5.4–5.5, which
//! exist only because cube-vector maps interpolate per vertex.
//!
//! # The §6.1 comparison primitives (our reading of the text)
//!
//! "Context-blind samples" keep only x_p, n̂_p and a bounding ball: radius R = √(a² + b²), the
//! ball around x_p holding r_p. All are shaded with the flat n̂_p.
//! - [`DpPrimitive::Square`]: a square parallel to the view plane at x_p. The text says
//!   "width equal to the radius"; we read it as half-width R (the square circumscribing the
//!   ball's projection, as QSplat [99] sizes splats to the sphere), because a square only R
//!   wide would leave holes between DPs whose rectangles just tile the surface.
//! - [`DpPrimitive::Rectangle`]: the disc of radius R on the tangent plane, projected
//!   orthographically along the view axis onto the view-parallel plane through x_p, is an
//!   ellipse with semi-axes R and R·|n̂·f|; the primitive is its bounding rectangle with sides
//!   along the ellipse's axes.
//! - [`DpPrimitive::Ellipse`]: that rectangle masked to the ellipse (fragments outside are
//!   discarded). The thesis masks with an alpha texture and blends with a depth offset; with a
//!   binary mask the blend only implements the mask, so we alpha-test and z-buffer.
//! - [`DpPrimitive::FlatRectangle`] (not in the thesis): r_p itself with the flat n̂_p, the
//!   same coverage as [`DpPrimitive::Differential`], so it isolates what eq. 5.3 adds.
//!
//! [`DpOutput::Normals`] and [`DpOutput::Ids`] write the model-space normal and the slot
//! index instead of a colour, for measuring seams; read them from single-sample renders (a
//! multisample resolve averages ids at edges).

mod geometry;
mod gpu;
#[cfg(not(target_arch = "wasm32"))]
mod headless;
mod pipeline;
mod software;
mod store;

use glam::Vec3;

pub use geometry::{
    DpView, QuadCorners, fragment_normal, fragment_rgba, frame_uniforms, primitive_quad,
    shade_pixel,
};
pub use gpu::DpRenderer;
#[cfg(not(target_arch = "wasm32"))]
pub use headless::DpHeadless;
pub use software::DpSoftwareRenderer;
pub use store::{DpStore, DpStoreError, dp_draw};

/// Lights a frame carries (`cas_shaders::types::DP_MAX_LIGHTS`).
pub const MAX_LIGHTS: usize = cas_shaders::types::DP_MAX_LIGHTS;

/// What each DP is drawn as (see the module docs for the §6.1 definitions).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DpPrimitive {
    /// r_p with the per-pixel normal of eq. 5.3 (§5.1), the thesis' renderer.
    #[default]
    Differential,
    /// View-parallel square of half-width R, flat normal.
    Square,
    /// View-parallel rectangle around the projected bounding disc, flat normal.
    Rectangle,
    /// The projected bounding disc (elliptical splat), flat normal.
    Ellipse,
    /// r_p with the flat normal n̂_p.
    FlatRectangle,
}

impl DpPrimitive {
    pub const ALL: [DpPrimitive; 5] = [
        DpPrimitive::Differential,
        DpPrimitive::Square,
        DpPrimitive::Rectangle,
        DpPrimitive::Ellipse,
        DpPrimitive::FlatRectangle,
    ];

    pub fn label(self) -> &'static str {
        match self {
            DpPrimitive::Differential => "differential",
            DpPrimitive::Square => "square",
            DpPrimitive::Rectangle => "rectangle",
            DpPrimitive::Ellipse => "ellipse",
            DpPrimitive::FlatRectangle => "flat rectangle",
        }
    }

    /// The `DP_PRIM_*` code of the shader.
    pub fn code(self) -> u32 {
        use cas_shaders::types::*;
        match self {
            DpPrimitive::Differential => DP_PRIM_DIFFERENTIAL,
            DpPrimitive::Square => DP_PRIM_SQUARE,
            DpPrimitive::Rectangle => DP_PRIM_RECTANGLE,
            DpPrimitive::Ellipse => DP_PRIM_ELLIPSE,
            DpPrimitive::FlatRectangle => DP_PRIM_FLAT_RECTANGLE,
        }
    }
}

/// What a covered pixel holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DpOutput {
    /// The lit colour.
    #[default]
    Shaded,
    /// The model-space unit normal as `n * 0.5 + 0.5` (alpha 1).
    Normals,
    /// Slot index + 1 in RGB (r the low byte, alpha 1); background is 0 ([`decode_id`]).
    Ids,
}

impl DpOutput {
    /// The `DP_OUT_*` code of the shader.
    pub fn code(self) -> u32 {
        use cas_shaders::types::*;
        match self {
            DpOutput::Shaded => DP_OUT_SHADED,
            DpOutput::Normals => DP_OUT_NORMALS,
            DpOutput::Ids => DP_OUT_IDS,
        }
    }
}

/// Where a light is; vectors are in view space (x right, y up, z towards the viewer), so the
/// lights move with the camera unless the caller moves them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightSource {
    /// Direction towards the light.
    Directional(Vec3),
    /// Position; `Point(Vec3::ZERO)` is a head light at the eye.
    Point(Vec3),
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DpLight {
    pub source: LightSource,
    /// RGB intensity.
    pub color: Vec3,
}

/// Blinn–Phong material and lights (the first [`MAX_LIGHTS`] are used).
#[derive(Clone, Debug, PartialEq)]
pub struct DpShading {
    /// `false` shows the raw albedo.
    pub lit: bool,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    /// Light the side facing the eye (flip normals that face away).
    pub two_sided: bool,
    /// Colour of DPs without their own.
    pub albedo: Vec3,
    pub lights: Vec<DpLight>,
}

impl Default for DpShading {
    /// A key light above right, a dim fill from the lower left and a head light at the eye.
    fn default() -> Self {
        DpShading {
            lit: true,
            ambient: 0.15,
            diffuse: 0.8,
            specular: 0.3,
            shininess: 32.0,
            two_sided: true,
            albedo: Vec3::splat(0.7),
            lights: vec![
                DpLight {
                    source: LightSource::Directional(Vec3::new(0.4, 0.6, 1.0).normalize()),
                    color: Vec3::splat(0.7),
                },
                DpLight {
                    source: LightSource::Directional(Vec3::new(-0.7, -0.3, 0.4).normalize()),
                    color: Vec3::splat(0.2),
                },
                DpLight {
                    source: LightSource::Point(Vec3::ZERO),
                    color: Vec3::splat(0.3),
                },
            ],
        }
    }
}

/// Everything about a DP frame except the camera, the viewport and the DPs.
#[derive(Clone, Debug, PartialEq)]
pub struct DpRenderSettings {
    pub primitive: DpPrimitive,
    pub output: DpOutput,
    pub shading: DpShading,
    /// Skip DPs whose normal faces away from the eye (at the DP's centre).
    pub backface_cull: bool,
    /// Clear colour, linear RGBA; alpha 0 marks background in read-back images.
    pub background: [f32; 4],
}

impl Default for DpRenderSettings {
    fn default() -> Self {
        DpRenderSettings {
            primitive: DpPrimitive::Differential,
            output: DpOutput::Shaded,
            shading: DpShading::default(),
            backface_cull: true,
            background: [0.0; 4],
        }
    }
}

/// What one DP frame drew.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DpFrameStats {
    /// Occupied slots.
    pub dps: u64,
    /// DPs drawn: software, those not culled; GPU, instances issued (every slot; culled and
    /// empty ones collapse in the vertex shader).
    pub drawn: u64,
    /// DP record bytes uploaded this frame (0 when nothing changed).
    pub uploaded_bytes: u64,
    /// Wall time of the frame in milliseconds (GPU: encode, submit and wait for completion,
    /// read-back excluded; software: the whole rasterisation).
    pub frame_ms: f64,
}

/// The slot index written by [`DpOutput::Ids`] at a pixel, `None` for background.
pub fn decode_id(rgba: [u8; 4]) -> Option<u32> {
    if rgba[3] < 128 {
        return None;
    }
    let id = u32::from(rgba[0]) | u32::from(rgba[1]) << 8 | u32::from(rgba[2]) << 16;
    id.checked_sub(1)
}

/// The unit normal written by [`DpOutput::Normals`] at a pixel, `None` for background.
pub fn decode_normal(rgba: [u8; 4]) -> Option<Vec3> {
    if rgba[3] < 128 {
        return None;
    }
    let n =
        Vec3::new(f32::from(rgba[0]), f32::from(rgba[1]), f32::from(rgba[2])) / 127.5 - Vec3::ONE;
    n.try_normalize()
}
