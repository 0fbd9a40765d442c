//! Per-frame uniforms from a camera, a viewport and the settings, through the same
//! `ViewGeometry` the server refines with (planes, focal length, matrices).

use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_shaders::types::{
    FLAG_BACKFACE_CULL, FLAG_TABLE_POINTS, FLAG_TWO_SIDED, FLAG_WRITE_POINTS, FrameUniforms,
    SAMPLE_MODE_PSEUDO, SAMPLE_MODE_QUASI,
};

use super::settings::{RenderSettings, Sampling};

/// The uniforms of one frame; `slot_count` slots are expanded into at most `point_capacity`
/// points.
pub fn frame_uniforms(
    camera: &Camera,
    viewport_px: [u32; 2],
    settings: &RenderSettings,
    slot_count: u32,
    point_capacity: u32,
    write_points: bool,
) -> FrameUniforms {
    let geometry = ViewGeometry::new(camera, viewport_px);
    let view = geometry.view_from_model();
    let clip = geometry.clip_from_view() * view;
    let eye = geometry.eye();
    let forward = geometry.forward();
    let s = &settings.shading;
    let light = s.light_view(&view);
    let mut flags = 0;
    if settings.backface_cull {
        flags |= FLAG_BACKFACE_CULL;
    }
    if write_points {
        flags |= FLAG_WRITE_POINTS;
    }
    if s.two_sided {
        flags |= FLAG_TWO_SIDED;
    }
    if !settings.grow_magnified_points {
        flags |= FLAG_TABLE_POINTS;
    }
    let sample_mode = match settings.sampling {
        Sampling::Quasi => SAMPLE_MODE_QUASI,
        Sampling::Pseudo => SAMPLE_MODE_PSEUDO,
    };
    FrameUniforms {
        clip_from_model: clip.to_cols_array_2d(),
        view_from_model: view.to_cols_array_2d(),
        planes: geometry.frustum_planes().map(|p| p.to_array()),
        eye_focal: [eye.x, eye.y, eye.z, geometry.focal_px()],
        forward_near: [forward.x, forward.y, forward.z, camera.near],
        light_view: [light.x, light.y, light.z, s.ambient],
        material: [
            s.diffuse,
            s.specular,
            s.shininess,
            if s.lit { 1.0 } else { 0.0 },
        ],
        viewport: [
            viewport_px[0].max(1) as f32,
            viewport_px[1].max(1) as f32,
            settings.point_size_px,
            settings.splat_scale,
        ],
        params: [slot_count, point_capacity, sample_mode, flags],
        seed: [settings.seed as u32, (settings.seed >> 32) as u32, 0, 0],
    }
}
