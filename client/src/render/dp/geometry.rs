//! The CPU twin of dp.wgsl: the quad each primitive draws, the fragment normal (eq. 5.3
//! through `cas_protocol::dp::tangent_normal`, the reference the shader must agree with), the
//! multi-light Blinn–Phong shading and the frame uniforms. The software renderer runs these
//! functions, so the two paths differ only in rasterisation.

use cas_protocol::dp::tangent_normal;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_shaders::types::{
    DP_FLAG_BACKFACE_CULL, DP_FLAG_LIT, DP_FLAG_TWO_SIDED, DP_HAS_COLOR, DP_OCCUPIED, DpDraw,
    DpFrameUniforms,
};
use glam::{Mat4, Vec2, Vec3, Vec4};

use super::{DpOutput, DpPrimitive, DpRenderSettings, DpShading, LightSource, MAX_LIGHTS};

/// A camera and viewport as the DP shaders see them (model space axes and matrices).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DpView {
    pub clip_from_model: Mat4,
    pub view_from_model: Mat4,
    pub eye: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub forward: Vec3,
}

impl DpView {
    pub fn new(camera: &Camera, viewport_px: [u32; 2]) -> Self {
        let g = ViewGeometry::new(camera, viewport_px.map(|v| v.max(1)));
        let view_from_model = g.view_from_model();
        let forward = g.forward();
        let right = forward.cross(Vec3::from(camera.up)).normalize_or_zero();
        DpView {
            clip_from_model: g.clip_from_view() * view_from_model,
            view_from_model,
            eye: g.eye(),
            right,
            up: right.cross(forward),
            forward,
        }
    }
}

/// The four corners of a primitive in triangle-strip order — unit corners (−1,−1), (1,−1),
/// (−1,1), (1,1) — with the `uv` varying of each (r_p coordinates or the unit square).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadCorners {
    pub positions: [Vec3; 4],
    pub uv: [Vec2; 4],
}

const UNIT_CORNERS: [Vec2; 4] = [
    Vec2::new(-1.0, -1.0),
    Vec2::new(1.0, -1.0),
    Vec2::new(-1.0, 1.0),
    Vec2::new(1.0, 1.0),
];

fn normal_of(d: &DpDraw) -> Vec3 {
    Vec3::from(d.dir_u).cross(Vec3::from(d.dir_v))
}

/// The quad `vs_dp` emits for `d`, or `None` for an empty or back-face-culled slot.
pub fn primitive_quad(
    d: &DpDraw,
    primitive: DpPrimitive,
    view: &DpView,
    backface_cull: bool,
) -> Option<QuadCorners> {
    if d.flags & DP_OCCUPIED == 0 {
        return None;
    }
    let position = Vec3::from(d.position);
    let n = normal_of(d);
    if backface_cull && n.dot(view.eye - position) < 0.0 {
        return None;
    }
    let [a, b] = d.half_extent;
    let radius = Vec2::from(d.half_extent).length();
    let (axis_x, axis_y, scale) = match primitive {
        DpPrimitive::Differential | DpPrimitive::FlatRectangle => (
            Vec3::from(d.dir_u) * a,
            Vec3::from(d.dir_v) * b,
            Vec2::new(a, b),
        ),
        DpPrimitive::Square => (view.right * radius, view.up * radius, Vec2::ONE),
        DpPrimitive::Rectangle | DpPrimitive::Ellipse => {
            let f = view.forward;
            let t1 = f.cross(n);
            let t1 = if t1.length_squared() < 1e-12 {
                view.right
            } else {
                t1.normalize()
            };
            let t2 = n.cross(t1);
            let t2_view = t2 - t2.dot(f) * f;
            (t1 * radius, t2_view * radius, Vec2::ONE)
        }
    };
    Some(QuadCorners {
        positions: UNIT_CORNERS.map(|c| position + axis_x * c.x + axis_y * c.y),
        uv: UNIT_CORNERS.map(|c| c * scale),
    })
}

/// The model-space normal `fs_dp` shades with at `uv` (unnormalised for the flat primitives).
pub fn fragment_normal(d: &DpDraw, primitive: DpPrimitive, uv: Vec2) -> Vec3 {
    let n = normal_of(d);
    if primitive != DpPrimitive::Differential {
        return n;
    }
    let local = tangent_normal(d.lambda_u, d.rho, uv.x, uv.y);
    Vec3::from(d.dir_u) * local.x + Vec3::from(d.dir_v) * local.y + n * local.z
}

/// Multi-light Blinn–Phong of `dp_shade`: per-pixel light vectors (point lights) and half
/// vectors, in view space. Unclamped, as the shader's output before the target clamps it.
pub fn shade_pixel(albedo: Vec3, normal_view: Vec3, pos_view: Vec3, s: &DpShading) -> Vec3 {
    if !s.lit {
        return albedo;
    }
    let len = normal_view.length();
    if len.is_nan() || len <= 0.0 {
        return albedo * s.ambient;
    }
    let mut n = normal_view / len;
    let v = (-pos_view).normalize_or_zero();
    if s.two_sided && n.dot(v) < 0.0 {
        n = -n;
    }
    let mut color = albedo * s.ambient;
    for light in s.lights.iter().take(MAX_LIGHTS) {
        let l = match light.source {
            LightSource::Directional(d) => d,
            LightSource::Point(p) => p - pos_view,
        }
        .normalize_or_zero();
        let diffuse = n.dot(l).max(0.0);
        let h = (l + v).normalize_or_zero();
        let specular = if diffuse > 0.0 {
            n.dot(h).max(0.0).powf(s.shininess)
        } else {
            0.0
        };
        color +=
            light.color * (albedo * (s.diffuse * diffuse) + Vec3::splat(s.specular * specular));
    }
    color
}

/// What `fs_dp` writes at a fragment with varyings `uv` and `pos_view` (RGBA, 0..1 before
/// clamping), or `None` where it discards.
pub fn fragment_rgba(
    d: &DpDraw,
    slot: u32,
    uv: Vec2,
    pos_view: Vec3,
    view: &DpView,
    settings: &DpRenderSettings,
) -> Option<Vec4> {
    if settings.primitive == DpPrimitive::Ellipse && uv.length_squared() > 1.0 {
        return None;
    }
    if settings.output == DpOutput::Ids {
        let id = slot + 1;
        let c = [id & 255, (id >> 8) & 255, (id >> 16) & 255].map(|v| v as f32 / 255.0);
        return Some(Vec4::new(c[0], c[1], c[2], 1.0));
    }
    let normal = fragment_normal(d, settings.primitive, uv);
    if settings.output == DpOutput::Normals {
        return Some((normal.normalize_or_zero() * 0.5 + Vec3::splat(0.5)).extend(1.0));
    }
    let albedo = if d.flags & DP_HAS_COLOR != 0 {
        Vec3::new(
            (d.color & 255) as f32,
            ((d.color >> 8) & 255) as f32,
            ((d.color >> 16) & 255) as f32,
        ) / 255.0
    } else {
        settings.shading.albedo
    };
    let normal_view = view.view_from_model.transform_vector3(normal);
    Some(shade_pixel(albedo, normal_view, pos_view, &settings.shading).extend(1.0))
}

/// The uniforms of one frame over `slot_count` slots.
pub fn frame_uniforms(
    view: &DpView,
    slot_count: u32,
    settings: &DpRenderSettings,
) -> DpFrameUniforms {
    let s = &settings.shading;
    let mut lights = [[0.0; 4]; MAX_LIGHTS];
    let mut light_colors = [[0.0; 4]; MAX_LIGHTS];
    let count = s.lights.len().min(MAX_LIGHTS);
    for (i, light) in s.lights.iter().take(MAX_LIGHTS).enumerate() {
        lights[i] = match light.source {
            LightSource::Directional(d) => d.normalize_or_zero().extend(0.0),
            LightSource::Point(p) => p.extend(1.0),
        }
        .to_array();
        light_colors[i] = light.color.extend(0.0).to_array();
    }
    let mut flags = 0;
    if s.lit {
        flags |= DP_FLAG_LIT;
    }
    if s.two_sided {
        flags |= DP_FLAG_TWO_SIDED;
    }
    if settings.backface_cull {
        flags |= DP_FLAG_BACKFACE_CULL;
    }
    DpFrameUniforms {
        clip_from_model: view.clip_from_model.to_cols_array_2d(),
        view_from_model: view.view_from_model.to_cols_array_2d(),
        eye: view.eye.extend(s.ambient).to_array(),
        right: view.right.extend(s.diffuse).to_array(),
        up: view.up.extend(s.specular).to_array(),
        forward: view.forward.extend(s.shininess).to_array(),
        albedo: s.albedo.extend(count as f32).to_array(),
        lights,
        light_colors,
        params: [
            slot_count,
            settings.primitive.code(),
            settings.output.code(),
            flags,
        ],
    }
}
