// Screen-space helpers shared by the point and node-view shaders.

// Corner `vertex` (0..4, triangle-strip order) of a square around a clip-space centre.
fn square_corner(center: vec4<f32>, vertex: u32, size_px: f32) -> vec4<f32> {
    let corner = vec2<f32>(f32(vertex & 1u), f32(vertex >> 1u)) * 2.0 - 1.0;
    let ndc_per_px = 2.0 / frame.viewport.xy;
    var clip = center;
    clip.x += corner.x * 0.5 * size_px * ndc_per_px.x * center.w;
    clip.y += corner.y * 0.5 * size_px * ndc_per_px.y * center.w;
    return clip;
}

// A position outside every clip plane: a vertex of an invisible instance collapses there.
const CLIPPED: vec4<f32> = vec4<f32>(2.0, 2.0, 2.0, 1.0);

const NEUTRAL_GREY: vec3<f32> = vec3<f32>(0.7, 0.7, 0.7); // NO_COLOR_GREY of cas_protocol::generate

fn node_albedo(node: GpuNode) -> vec3<f32> {
    if (node.flags & NODE_HAS_COLOR) != 0u {
        return clamp(node.mu_c, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    return NEUTRAL_GREY;
}

// Largest point-size scale: cas_shaders::types::POINT_SCALE_MAX.
const POINT_SCALE_MAX: f32 = 8.0;

// GpuPoint.color: RGB in the low three bytes, the point-size scale as (scale - 1) / (max - 1)
// in the fourth (cas_shaders::types::pack_point_scale), so scale 1 is exactly 0.
fn pack_point_color(rgb: vec3<f32>, scale: f32) -> u32 {
    return pack4x8unorm(vec4<f32>(rgb, (scale - 1.0) / (POINT_SCALE_MAX - 1.0)));
}

fn point_scale_of(color: u32) -> f32 {
    return 1.0 + f32(color >> 24u) / 255.0 * (POINT_SCALE_MAX - 1.0);
}
