// Draws generated points (from the compute pass or uploaded from the CPU) as screen-aligned
// squares `frame.viewport.z` pixels wide times the point's size scale (the colour's fourth
// byte: above 1 only for nodes past Table 3.1's 4 px): instance = point, four strip vertices
// = corners.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> points: array<GpuPoint>;
// The node buffer, for each point's node's light visibility.
@group(0) @binding(2) var<storage, read> nodes: array<GpuNode>;

struct PointOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec4<f32>,
}

@vertex
fn vs_point(@builtin(vertex_index) vertex: u32, @builtin(instance_index) instance: u32) -> PointOut {
    let p = points[instance];
    let center = frame.clip_from_model * vec4<f32>(p.position, 1.0);
    var out: PointOut;
    out.clip = square_corner(center, vertex, frame.viewport.z * point_scale_of(p.color));
    let albedo = unpack4x8unorm(p.color).rgb;
    let visibility = nodes[p.slot].visibility;
    out.color = vec4<f32>(shade_visible(albedo, p.normal, p.position, visibility), 1.0);
    return out;
}

@fragment
fn fs_color(in: PointOut) -> @location(0) vec4<f32> {
    return in.color;
}
