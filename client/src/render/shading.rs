//! The CPU twin of shading.wgsl (Blinn–Phong from the point normal, two-sided), used by the
//! software rasteriser so both paths light a point the same way.

use glam::{Mat4, Vec3};

use super::settings::Shading;

/// The direction toward a shadow-casting light a front end shades with (`Shading::
/// light_dir_model`): for a point light, from the centre of the model's box (one direction for
/// the whole model; an approximation for a light close to it).
pub fn model_light_direction(
    light: &cas_protocol::msg::LightSource,
    info: &cas_protocol::msg::ModelInfo,
) -> Vec3 {
    let q = &info.codec.quant;
    let centre = (Vec3::from(q.bbox_min) + Vec3::from(q.bbox_max)) * 0.5;
    Vec3::from(light.direction_from(centre.to_array()))
}

/// Lit colour of a point with `albedo` (0..1), normal and position in model space.
pub fn shade(
    albedo: Vec3,
    normal_model: Vec3,
    position_model: Vec3,
    view_from_model: &Mat4,
    s: &Shading,
) -> Vec3 {
    shade_visible(
        albedo,
        normal_model,
        position_model,
        view_from_model,
        s,
        1.0,
    )
}

/// [`shade`] for a point that sees `visibility` of the light (thesis ch. 7): the light's
/// diffuse and specular terms scaled by it, the ambient term not.
pub fn shade_visible(
    albedo: Vec3,
    normal_model: Vec3,
    position_model: Vec3,
    view_from_model: &Mat4,
    s: &Shading,
    visibility: f32,
) -> Vec3 {
    if !s.lit {
        return albedo;
    }
    let pos_view = view_from_model.transform_point3(position_model);
    let n = view_from_model.transform_vector3(normal_model);
    let len = n.length();
    if len.is_nan() || len <= 0.0 {
        return albedo * s.ambient;
    }
    let mut n = n / len;
    let v = (-pos_view).normalize_or_zero();
    if s.two_sided && n.dot(v) < 0.0 {
        n = -n;
    }
    let l = s.light_view(view_from_model);
    let diffuse = n.dot(l).max(0.0);
    let h = (l + v).normalize_or_zero();
    let specular = if diffuse > 0.0 {
        n.dot(h).max(0.0).powf(s.shininess)
    } else {
        0.0
    };
    albedo * (s.ambient + s.diffuse * diffuse * visibility)
        + Vec3::splat(s.specular * specular * visibility)
}
