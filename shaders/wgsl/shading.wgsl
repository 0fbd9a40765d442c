// Diffuse + specular (Blinn-Phong) shading of a point or node from its normal, in view space,
// with the light direction a uniform so the viewer can move it. Mirrored on the CPU by
// `cas_client::render::shading` for the software rasteriser.

fn shade(albedo: vec3<f32>, normal_model: vec3<f32>, position_model: vec3<f32>) -> vec3<f32> {
    return shade_visible(albedo, normal_model, position_model, 1.0);
}

// `shade` for a point that sees `visibility` of the light (thesis ch. 7): the diffuse and
// specular terms scaled by it, the ambient term not.
fn shade_visible(
    albedo: vec3<f32>,
    normal_model: vec3<f32>,
    position_model: vec3<f32>,
    visibility: f32,
) -> vec3<f32> {
    if frame.material.w == 0.0 {
        return albedo;
    }
    let pos_view = (frame.view_from_model * vec4<f32>(position_model, 1.0)).xyz;
    var n = (frame.view_from_model * vec4<f32>(normal_model, 0.0)).xyz;
    let len = length(n);
    if !(len > 0.0) {
        return albedo * frame.light_view.w;
    }
    n = n / len;
    let v = normalize(-pos_view);
    // Scanned normals often have no consistent sign: light the side that faces the eye.
    if (frame.params.w & FLAG_TWO_SIDED) != 0u && dot(n, v) < 0.0 {
        n = -n;
    }
    let l = frame.light_view.xyz;
    let diffuse = max(dot(n, l), 0.0);
    let h = normalize(l + v);
    let specular = select(0.0, pow(max(dot(n, h), 0.0), frame.material.z), diffuse > 0.0);
    return albedo * (frame.light_view.w + frame.material.x * diffuse * visibility)
        + vec3<f32>(frame.material.y * specular * visibility);
}
