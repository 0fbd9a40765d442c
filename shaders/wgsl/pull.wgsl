// Vertex pulling, the alternative to compute expansion (measured against it by the
// generation benchmark): instance = node slot, vertex = point index × 6 + corner of a
// two-triangle square. Every vertex repeats the node's culling and count and generates its
// point, so nothing is stored between passes, at the price of MAX_POINTS × 6 vertex
// invocations per node, most of them collapsed. A node past 4 px gets more points
// (cull.wgsl's magnified_draw) up to the MAX_POINTS this draw has vertices for; beyond that
// it draws MAX_POINTS larger ones, of the same total area, up to POINT_SCALE_MAX (approximate:
// the compute path and the CPU draw every point; pulled close-ups leave up to a few tenths of
// a percent of holes and larger squares). Growing MAX_POINTS to the quasi table's 1024 would
// cost 6,144 vertex invocations per node every frame, far views included.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> tables: Tables;
@group(0) @binding(2) var<storage, read> nodes: array<GpuNode>;
@group(0) @binding(3) var<storage, read> quasi: array<vec4<f32>>;

// Points per node this draw has vertices for (cas_shaders::types::PULL_MAX_POINTS): Table
// 3.1's largest count; the larger nodes of a close-up draw this many larger points.
const MAX_POINTS: u32 = 54u;

struct PullOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec4<f32>,
}

@vertex
fn vs_pull(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> PullOut {
    var out: PullOut;
    out.clip = CLIPPED;
    out.color = vec4<f32>(0.0);
    let index = vertex / 6u;
    let node = nodes[slot];
    let draw = node_draw(node);
    let drawn = min(draw.count, MAX_POINTS);
    if index >= drawn {
        return out;
    }
    let area_scale = sqrt(f32(draw.count) / f32(max(drawn, 1u)));
    let p = generate_point(node, slot, index, min(draw.size_scale * area_scale, POINT_SCALE_MAX));
    // Triangle list corners of the square in strip numbering: 0 1 2 / 2 1 3.
    let corner = array<u32, 6>(0u, 1u, 2u, 2u, 1u, 3u)[vertex % 6u];
    // The scale read back from the packed colour, so the size is quantized as on every path.
    let size_px = frame.viewport.z * point_scale_of(p.color);
    out.clip = square_corner(frame.clip_from_model * vec4<f32>(p.position, 1.0), corner, size_px);
    out.color = vec4<f32>(
        shade_visible(unpack4x8unorm(p.color).rgb, p.normal, p.position, node.visibility),
        1.0,
    );
    return out;
}

@fragment
fn fs_pull(in: PullOut) -> @location(0) vec4<f32> {
    return in.color;
}
