// Shared declarations of every shader module: the per-frame uniforms, the GPU node record,
// the generated-point record and the per-node draw ranges. Layouts are mirrored byte for byte
// by `cas_shaders::types` (size asserts there); keep the two in step.

struct Frame {
    clip_from_model: mat4x4<f32>,
    view_from_model: mat4x4<f32>,
    // Inward frustum planes in model space: p is inside when dot(n, p) + w >= 0.
    planes: array<vec4<f32>, 6>,
    // xyz: eye (model space); w: focal length F in pixels.
    eye_focal: vec4<f32>,
    // xyz: unit view direction; w: near plane distance.
    forward_near: vec4<f32>,
    // xyz: unit direction towards the light, view space; w: ambient term.
    light_view: vec4<f32>,
    // diffuse, specular, shininess, lit (1) or unlit (0).
    material: vec4<f32>,
    // width, height in pixels; point diameter in pixels; splat scale in sigmas.
    viewport: vec4<f32>,
    // slot count, point capacity, sample mode (0 quasi, 1 pseudo), flags (FLAG_*).
    params: vec4<u32>,
    // pseudo-random frame seed (lo, hi), render mode, unused.
    seed: vec4<u32>,
}

// params.w bits.
const FLAG_BACKFACE_CULL: u32 = 1u;
const FLAG_WRITE_POINTS: u32 = 2u;
const FLAG_TWO_SIDED: u32 = 4u;
const FLAG_TABLE_POINTS: u32 = 8u;

// GpuNode.flags bits.
const NODE_OCCUPIED: u32 = 1u;
const NODE_HAS_COLOR: u32 = 2u;

struct GpuNode {
    mu_p: vec3<f32>,
    flags: u32,
    // xyz: axis f_p^i; w: sigma_p^i.
    frame_p: array<vec4<f32>, 3>,
    // xyz: axis f_n^i; w: sigma_n^1, sigma_n^2, 0.
    frame_n: array<vec4<f32>, 3>,
    mu_c: vec3<f32>,
    id_lo: u32,
    // xyz: axis f_c^i; w: sigma_c^i.
    frame_c: array<vec4<f32>, 3>,
    // sin and cos of the normal-cone half-angle gamma*sigma_n^1 (1, 0 when never culled).
    cone_sin: f32,
    cone_cos: f32,
    id_hi: u32,
    // The light's visible fraction at the node (1 without shadows).
    visibility: f32,
}

struct GpuPoint {
    position: vec3<f32>,
    // RGB8 unorm in the low bytes, as pack4x8unorm; the fourth byte is the point-size
    // scale (pack_point_color in sprite.wgsl), 0 for the base size.
    color: u32,
    normal: vec3<f32>,
    slot: u32,
}

// Where the points of one node slot were written this frame.
struct NodeDraw {
    offset: u32,
    count: u32,
}

const GAMMA: f32 = 3.5;
const TAU: f32 = 6.283185307179586;
