// Differential point rendering (thesis §5.1) and the splatting primitives of §6.1 it is
// compared with. One instance per slot of the DP storage buffer, four vertices (a triangle
// strip) pulled from it; no vertex buffers. The quad is real geometry at its true depth and
// each fragment is lit per pixel. Layouts mirror `cas_shaders::types::{DpFrameUniforms,
// DpDraw}`; the CPU twin of every function here is `cas_client::render::dp::geometry`.

struct DpFrame {
    clip_from_model: mat4x4<f32>,
    view_from_model: mat4x4<f32>,
    // xyz eye (model space); w ambient.
    eye: vec4<f32>,
    // xyz camera right (model space); w diffuse.
    right: vec4<f32>,
    // xyz camera up (model space); w specular.
    up: vec4<f32>,
    // xyz unit view direction (model space); w shininess.
    forward: vec4<f32>,
    // rgb default albedo; w number of lights.
    albedo: vec4<f32>,
    // View space: xyz direction towards the light (w 0) or the light's position (w 1).
    lights: array<vec4<f32>, 4>,
    light_colors: array<vec4<f32>, 4>,
    // slot count, primitive, output, flags.
    params: vec4<u32>,
}

struct DpDraw {
    position: vec3<f32>,
    lambda_u: f32,
    dir_u: vec3<f32>,
    rho: f32,
    dir_v: vec3<f32>,
    color: u32,
    half_extent: vec2<f32>,
    flags: u32,
    pad: u32,
}

const DP_PRIM_DIFFERENTIAL: u32 = 0u;
const DP_PRIM_SQUARE: u32 = 1u;
const DP_PRIM_RECTANGLE: u32 = 2u;
const DP_PRIM_ELLIPSE: u32 = 3u;
const DP_PRIM_FLAT_RECTANGLE: u32 = 4u;
const DP_OUT_SHADED: u32 = 0u;
const DP_OUT_NORMALS: u32 = 1u;
const DP_OUT_IDS: u32 = 2u;
const DP_FLAG_LIT: u32 = 1u;
const DP_FLAG_TWO_SIDED: u32 = 2u;
const DP_FLAG_BACKFACE_CULL: u32 = 4u;
const DP_OCCUPIED: u32 = 1u;
const DP_HAS_COLOR: u32 = 2u;
const DP_CLIPPED: vec4<f32> = vec4<f32>(2.0, 2.0, 2.0, 1.0);

@group(0) @binding(0) var<uniform> dpf: DpFrame;
@group(0) @binding(1) var<storage, read> dps: array<DpDraw>;

struct DpOut {
    @builtin(position) clip: vec4<f32>,
    // Differential / flat rectangle: (u, v) on r_p in model units; other primitives: the
    // corner's position in the unit square (the ellipse discards outside the unit disc).
    @location(0) uv: vec2<f32>,
    @location(1) pos_view: vec3<f32>,
    @location(2) @interpolate(flat) slot: u32,
}

fn dp_normal(d: DpDraw) -> vec3<f32> {
    return cross(d.dir_u, d.dir_v);
}

// Centre and the two half axes of the quad a primitive draws; `.w` of the axes is the scale
// from the unit corner to `uv`.
struct DpQuad {
    axis_x: vec4<f32>,
    axis_y: vec4<f32>,
}

fn dp_quad(d: DpDraw, primitive: u32) -> DpQuad {
    var q: DpQuad;
    let a = d.half_extent.x;
    let b = d.half_extent.y;
    if primitive == DP_PRIM_DIFFERENTIAL || primitive == DP_PRIM_FLAT_RECTANGLE {
        q.axis_x = vec4<f32>(d.dir_u * a, a);
        q.axis_y = vec4<f32>(d.dir_v * b, b);
        return q;
    }
    // The context-blind sample: a bounding ball of radius R around x_p holding r_p.
    let radius = length(d.half_extent);
    if primitive == DP_PRIM_SQUARE {
        q.axis_x = vec4<f32>(dpf.right.xyz * radius, 1.0);
        q.axis_y = vec4<f32>(dpf.up.xyz * radius, 1.0);
        return q;
    }
    // The disc of radius R on the tangent plane projected orthographically along the view
    // axis onto the view-parallel plane through x_p: major axis t1 (length R), minor axis the
    // projection of t2 = n × t1 (length R |n·f|).
    let n = dp_normal(d);
    let f = dpf.forward.xyz;
    var t1 = cross(f, n);
    if dot(t1, t1) < 1e-12 {
        t1 = dpf.right.xyz;
    } else {
        t1 = normalize(t1);
    }
    let t2 = cross(n, t1);
    let t2_view = t2 - dot(t2, f) * f;
    q.axis_x = vec4<f32>(t1 * radius, 1.0);
    q.axis_y = vec4<f32>(t2_view * radius, 1.0);
    return q;
}

// Eq. 5.3 in the DP's frame, exactly as `cas_protocol::dp::tangent_normal`.
fn dp_tangent_normal(lambda_u: f32, rho: f32, u: f32, v: f32) -> vec3<f32> {
    let r2 = u * u + v * v;
    var slope = lambda_u;
    if r2 > 1.17549435e-38 {
        let psi = (u * u + rho * v * v) / sqrt(r2);
        let arg = lambda_u * psi;
        if abs(arg) >= 1e-4 {
            slope = asin(clamp(arg, -1.0, 1.0)) / psi;
        }
    }
    let n = vec3<f32>(-slope * u, -slope * rho * v, 1.0);
    return n / length(n);
}

fn dp_shade(albedo: vec3<f32>, normal_view: vec3<f32>, pos_view: vec3<f32>) -> vec3<f32> {
    let flags = dpf.params.w;
    if (flags & DP_FLAG_LIT) == 0u {
        return albedo;
    }
    let len = length(normal_view);
    if !(len > 0.0) {
        return albedo * dpf.eye.w;
    }
    var n = normal_view / len;
    let v = normalize(-pos_view);
    if (flags & DP_FLAG_TWO_SIDED) != 0u && dot(n, v) < 0.0 {
        n = -n;
    }
    var color = albedo * dpf.eye.w;
    let count = min(u32(dpf.albedo.w), 4u);
    for (var i = 0u; i < count; i++) {
        let light = dpf.lights[i];
        // Per-pixel light vector (towards a point light from this pixel) and half vector.
        var l = light.xyz;
        if light.w != 0.0 {
            l = light.xyz - pos_view;
        }
        l = normalize(l);
        let diffuse = max(dot(n, l), 0.0);
        let h = normalize(l + v);
        let specular = select(0.0, pow(max(dot(n, h), 0.0), dpf.forward.w), diffuse > 0.0);
        color += dpf.light_colors[i].xyz * (albedo * (dpf.right.w * diffuse) + vec3<f32>(dpf.up.w * specular));
    }
    return color;
}

@vertex
fn vs_dp(@builtin(vertex_index) vertex: u32, @builtin(instance_index) slot: u32) -> DpOut {
    var out: DpOut;
    out.clip = DP_CLIPPED;
    out.uv = vec2<f32>(0.0);
    out.pos_view = vec3<f32>(0.0);
    out.slot = slot;
    let d = dps[slot];
    if (d.flags & DP_OCCUPIED) == 0u {
        return out;
    }
    if (dpf.params.w & DP_FLAG_BACKFACE_CULL) != 0u && dot(dp_normal(d), dpf.eye.xyz - d.position) < 0.0 {
        return out;
    }
    let q = dp_quad(d, dpf.params.y);
    let corner = vec2<f32>(f32(vertex & 1u), f32(vertex >> 1u)) * 2.0 - 1.0;
    let p = d.position + q.axis_x.xyz * corner.x + q.axis_y.xyz * corner.y;
    out.clip = dpf.clip_from_model * vec4<f32>(p, 1.0);
    out.uv = vec2<f32>(corner.x * q.axis_x.w, corner.y * q.axis_y.w);
    out.pos_view = (dpf.view_from_model * vec4<f32>(p, 1.0)).xyz;
    return out;
}

@fragment
fn fs_dp(in: DpOut) -> @location(0) vec4<f32> {
    let d = dps[in.slot];
    let primitive = dpf.params.y;
    if primitive == DP_PRIM_ELLIPSE && dot(in.uv, in.uv) > 1.0 {
        discard;
    }
    let output = dpf.params.z;
    if output == DP_OUT_IDS {
        let id = in.slot + 1u;
        return vec4<f32>(f32(id & 255u), f32((id >> 8u) & 255u), f32((id >> 16u) & 255u), 255.0) / 255.0;
    }
    var normal = dp_normal(d);
    if primitive == DP_PRIM_DIFFERENTIAL {
        let local = dp_tangent_normal(d.lambda_u, d.rho, in.uv.x, in.uv.y);
        normal = d.dir_u * local.x + d.dir_v * local.y + normal * local.z;
    }
    if output == DP_OUT_NORMALS {
        return vec4<f32>(normalize(normal) * 0.5 + 0.5, 1.0);
    }
    var albedo = dpf.albedo.xyz;
    if (d.flags & DP_HAS_COLOR) != 0u {
        albedo = unpack4x8unorm(d.color).xyz;
    }
    let normal_view = (dpf.view_from_model * vec4<f32>(normal, 0.0)).xyz;
    return vec4<f32>(dp_shade(albedo, normal_view, in.pos_view), 1.0);
}
