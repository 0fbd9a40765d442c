// Inspection views of the cut, one instance per node slot (culled or empty slots collapse):
// node means (Fig 5.8a), screen-aligned square splats, elliptical splats spanned by the two
// largest axes (§6.2.1) and the ellipsoids at gamma*sigma (Fig 2.3, 3.7). Visibility comes
// from the count the culling pass wrote for the slot.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> nodes: array<GpuNode>;
@group(0) @binding(2) var<storage, read> draws: array<NodeDraw>;

struct NodeOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) color: vec4<f32>,
    // Position inside the splat's unit disc (ellipses only).
    @location(1) disc: vec2<f32>,
}

fn hidden() -> NodeOut {
    var out: NodeOut;
    out.clip = CLIPPED;
    out.color = vec4<f32>(0.0);
    out.disc = vec2<f32>(0.0);
    return out;
}

fn shaded_node(node: GpuNode) -> vec4<f32> {
    return vec4<f32>(shade_visible(node_albedo(node), node.frame_n[2].xyz, node.mu_p, node.visibility), 1.0);
}

@vertex
fn vs_mean(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> NodeOut {
    if draws[slot].count == 0u {
        return hidden();
    }
    let node = nodes[slot];
    var out: NodeOut;
    out.clip = square_corner(frame.clip_from_model * vec4<f32>(node.mu_p, 1.0), vertex, frame.viewport.z);
    out.color = shaded_node(node);
    out.disc = vec2<f32>(0.0);
    return out;
}

@vertex
fn vs_square(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> NodeOut {
    if draws[slot].count == 0u {
        return hidden();
    }
    let node = nodes[slot];
    let z = dot(frame.forward_near.xyz, node.mu_p - frame.eye_focal.xyz);
    let side_px = 2.0 * frame.viewport.w * node.frame_p[0].w * frame.eye_focal.w / max(z, frame.forward_near.w);
    var out: NodeOut;
    out.clip = square_corner(frame.clip_from_model * vec4<f32>(node.mu_p, 1.0), vertex, max(side_px, frame.viewport.z));
    out.color = shaded_node(node);
    out.disc = vec2<f32>(0.0);
    return out;
}

@vertex
fn vs_ellipse(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> NodeOut {
    if draws[slot].count == 0u {
        return hidden();
    }
    let node = nodes[slot];
    let corner = vec2<f32>(f32(vertex & 1u), f32(vertex >> 1u)) * 2.0 - 1.0;
    let s = frame.viewport.w;
    let p = node.mu_p
        + node.frame_p[0].xyz * (corner.x * s * node.frame_p[0].w)
        + node.frame_p[1].xyz * (corner.y * s * node.frame_p[1].w);
    var out: NodeOut;
    out.clip = frame.clip_from_model * vec4<f32>(p, 1.0);
    out.color = shaded_node(node);
    out.disc = corner;
    return out;
}

@fragment
fn fs_node(in: NodeOut) -> @location(0) vec4<f32> {
    return in.color;
}

@fragment
fn fs_ellipse(in: NodeOut) -> @location(0) vec4<f32> {
    if dot(in.disc, in.disc) > 1.0 {
        discard;
    }
    return in.color;
}

// UV sphere of ELLIPSOID_STACKS x ELLIPSOID_SLICES quads, six vertices each.
const ELLIPSOID_STACKS: u32 = 6u;
const ELLIPSOID_SLICES: u32 = 8u;
const ELLIPSOID_VERTICES: u32 = 288u;

fn unit_sphere_vertex(vertex: u32) -> vec3<f32> {
    let quad = vertex / 6u;
    // Two triangles of the quad: (0,0) (1,0) (0,1) / (0,1) (1,0) (1,1).
    let corner = array<vec2<u32>, 6>(
        vec2<u32>(0u, 0u), vec2<u32>(1u, 0u), vec2<u32>(0u, 1u),
        vec2<u32>(0u, 1u), vec2<u32>(1u, 0u), vec2<u32>(1u, 1u),
    )[vertex % 6u];
    let stack = quad / ELLIPSOID_SLICES + corner.y;
    let slice = quad % ELLIPSOID_SLICES + corner.x;
    let polar = f32(stack) / f32(ELLIPSOID_STACKS) * 3.14159265;
    let azimuth = f32(slice) / f32(ELLIPSOID_SLICES) * TAU;
    return vec3<f32>(sin(polar) * cos(azimuth), sin(polar) * sin(azimuth), cos(polar));
}

@vertex
fn vs_ellipsoid(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> NodeOut {
    if draws[slot].count == 0u || vertex >= ELLIPSOID_VERTICES {
        return hidden();
    }
    let node = nodes[slot];
    let u = unit_sphere_vertex(vertex);
    let radii = vec3<f32>(node.frame_p[0].w, node.frame_p[1].w, node.frame_p[2].w) * GAMMA;
    let p = node.mu_p + node.frame_p[0].xyz * (u.x * radii.x) + node.frame_p[1].xyz * (u.y * radii.y)
        + node.frame_p[2].xyz * (u.z * radii.z);
    // Ellipsoid normal: the inverse-transpose of the axis scaling applied to the sphere normal.
    let n = node.frame_p[0].xyz * (u.x / radii.x) + node.frame_p[1].xyz * (u.y / radii.y)
        + node.frame_p[2].xyz * (u.z / radii.z);
    var out: NodeOut;
    out.clip = frame.clip_from_model * vec4<f32>(p, 1.0);
    out.color = vec4<f32>(shade_visible(node_albedo(node), n, p, node.visibility), 1.0);
    out.disc = vec2<f32>(0.0);
    return out;
}
