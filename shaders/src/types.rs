//! `#[repr(C)]` mirrors of the structs the WGSL modules share with the host. WGSL lays out
//! `vec3<f32>` with 16-byte alignment, so every vec3 here is followed by a 4-byte scalar that
//! fills its slot; the size asserts at the bottom catch any drift between the two sides.

use bytemuck::{Pod, Zeroable};

/// `Frame` in common.wgsl: everything that changes per frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct FrameUniforms {
    pub clip_from_model: [[f32; 4]; 4],
    pub view_from_model: [[f32; 4]; 4],
    /// Inward frustum planes (n, w): p inside when n·p + w ≥ 0.
    pub planes: [[f32; 4]; 6],
    /// xyz eye, w focal length in pixels.
    pub eye_focal: [f32; 4],
    /// xyz unit view direction, w near plane.
    pub forward_near: [f32; 4],
    /// xyz unit direction towards the light in view space, w ambient.
    pub light_view: [f32; 4],
    /// diffuse, specular, shininess, lit (1.0) or unlit (0.0).
    pub material: [f32; 4],
    /// width px, height px, point diameter px, splat scale in σ.
    pub viewport: [f32; 4],
    /// slot count, point capacity, sample mode, flags.
    pub params: [u32; 4],
    /// pseudo-random seed lo, hi, render mode, unused.
    pub seed: [u32; 4],
}

/// `params[2]` values.
pub const SAMPLE_MODE_QUASI: u32 = 0;
pub const SAMPLE_MODE_PSEUDO: u32 = 1;

/// `params[3]` bits.
pub const FLAG_BACKFACE_CULL: u32 = 1;
pub const FLAG_WRITE_POINTS: u32 = 2;
pub const FLAG_TWO_SIDED: u32 = 4;
/// Nodes past 4 px drawn as the thesis did: Table 3.1's 4 px count at the base size (no
/// growth by `cas_protocol::point_count::point_draw`).
pub const FLAG_TABLE_POINTS: u32 = 8;

/// `GpuNode.flags` bits.
pub const NODE_OCCUPIED: u32 = 1;
pub const NODE_HAS_COLOR: u32 = 2;

/// `GpuNode` in common.wgsl: one decoded statistical node in a slot of the node buffer.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuNode {
    pub mu_p: [f32; 3],
    pub flags: u32,
    /// xyz f_p^i, w σ_p^i.
    pub frame_p: [[f32; 4]; 3],
    /// xyz f_n^i, w σ_n¹, σ_n², 0.
    pub frame_n: [[f32; 4]; 3],
    pub mu_c: [f32; 3],
    /// Low 32 bits of the node id (pseudo-random streams are per node).
    pub id_lo: u32,
    /// xyz f_c^i, w σ_c^i.
    pub frame_c: [[f32; 4]; 3],
    pub cone_sin: f32,
    pub cone_cos: f32,
    pub id_hi: u32,
    /// The light's visible fraction at the node (1 without shadows), thesis ch. 7.
    pub visibility: f32,
}

/// `GpuPoint` in common.wgsl: one generated point.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuPoint {
    pub position: [f32; 3],
    /// RGB8 unorm as WGSL's `pack4x8unorm` (r in the low byte); the fourth byte, which no
    /// shader needs as alpha, carries the point-size scale ([`pack_point_scale`]), so a
    /// magnified node's larger points cost no extra bytes and the point keeps its 32 B.
    pub color: u32,
    pub normal: [f32; 3],
    /// Node slot the point came from.
    pub slot: u32,
}

/// Largest point-size scale the fourth colour byte of a [`GpuPoint`] encodes; equal to
/// `cas_protocol::point_count::MAX_POINT_SIZE_SCALE` (checked by cas-client) and to
/// `POINT_SCALE_MAX` in sprite.wgsl (checked by the naga test).
pub const POINT_SCALE_MAX: f32 = 8.0;

/// Most points a magnified node gets: `MAX_MAGNIFIED_POINTS` in cull.wgsl (checked by the
/// naga test) and in `cas_protocol::point_count` (checked by cas-client).
pub const MAX_MAGNIFIED_POINTS: f32 = 256.0;

/// `MAX_POINTS` in pull.wgsl (checked by the naga test): the points per node the
/// vertex-pulling draw has vertices for, six each. Table 3.1's largest count: every node pays
/// this many vertex invocations every frame, so the pull path stays at the thesis' cost and
/// draws magnified nodes as fewer, larger points.
pub const PULL_MAX_POINTS: u32 = 54;

/// `MAGNIFIED_DENSITY` in cull.wgsl, equal to `cas_protocol::point_count::MAGNIFIED_DENSITY`
/// (checked by cas-client and the naga test).
pub const MAGNIFIED_DENSITY: f32 = 3.0;

/// The fourth colour byte for a point-size scale in 1..=[`POINT_SCALE_MAX`]:
/// `(scale − 1)/(max − 1)` as unorm8, so the common scale 1 is exactly 0 and steps are
/// 7/255 ≈ 0.03. Rounds as WGSL's `pack4x8unorm` specifies, ⌊0.5 + 255·x⌋.
pub fn pack_point_scale(scale: f32) -> u32 {
    let unit = ((scale - 1.0) / (POINT_SCALE_MAX - 1.0)).clamp(0.0, 1.0);
    (0.5 + 255.0 * unit) as u32
}

/// The point-size scale a [`GpuPoint::color`] carries in its fourth byte.
pub fn unpack_point_scale(color: u32) -> f32 {
    1.0 + (color >> 24) as f32 / 255.0 * (POINT_SCALE_MAX - 1.0)
}

/// `NodeDraw` in common.wgsl: where a slot's points went this frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct NodeDraw {
    pub offset: u32,
    pub count: u32,
}

/// `DrawState` in generate.wgsl: indirect draw arguments, then this frame's counters.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct DrawState {
    pub vertex_count: u32,
    pub instance_count: u32,
    pub first_vertex: u32,
    pub first_instance: u32,
    /// Points requested by all visible nodes (may exceed the capacity).
    pub requested: u32,
    pub visible_nodes: u32,
    pub pad: [u32; 2],
}

/// `Tables` in cull.wgsl: the Table 3.1 counts.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct Tables {
    /// Counts for integer extents (a1, a2, a3) ∈ 1..=4 at `(a1-1)*16 + (a2-1)*4 + (a3-1)`.
    pub counts: [u32; 64],
}

impl Default for Tables {
    fn default() -> Self {
        Self { counts: [0; 64] }
    }
}

/// One entry of the uploaded quasi-random table (`UnitSample::to_array` of cas-protocol):
/// position (3), normal (2), colour (3) unit Gaussian components, read as two vec4.
pub type QuasiSample = [f32; 8];

/// `DpFrame` in dp.wgsl: the per-frame uniforms of the differential point renderer.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct DpFrameUniforms {
    pub clip_from_model: [[f32; 4]; 4],
    pub view_from_model: [[f32; 4]; 4],
    /// xyz eye (model space), w ambient.
    pub eye: [f32; 4],
    /// xyz camera right (model space), w diffuse.
    pub right: [f32; 4],
    /// xyz camera up (model space), w specular.
    pub up: [f32; 4],
    /// xyz unit view direction (model space), w shininess.
    pub forward: [f32; 4],
    /// rgb default albedo, w number of lights.
    pub albedo: [f32; 4],
    /// Per light, view space: xyz direction towards the light (w 0) or its position (w 1).
    pub lights: [[f32; 4]; DP_MAX_LIGHTS],
    /// Per light: rgb intensity, w unused.
    pub light_colors: [[f32; 4]; DP_MAX_LIGHTS],
    /// slot count, primitive (`DP_PRIM_*`), output (`DP_OUT_*`), flags (`DP_FLAG_*`).
    pub params: [u32; 4],
}

/// Lights `DpFrameUniforms` carries.
pub const DP_MAX_LIGHTS: usize = 4;

/// `DpFrameUniforms::params[1]`: what each DP is drawn as.
pub const DP_PRIM_DIFFERENTIAL: u32 = 0;
pub const DP_PRIM_SQUARE: u32 = 1;
pub const DP_PRIM_RECTANGLE: u32 = 2;
pub const DP_PRIM_ELLIPSE: u32 = 3;
pub const DP_PRIM_FLAT_RECTANGLE: u32 = 4;

/// `DpFrameUniforms::params[2]`: what a fragment writes.
pub const DP_OUT_SHADED: u32 = 0;
pub const DP_OUT_NORMALS: u32 = 1;
pub const DP_OUT_IDS: u32 = 2;

/// `DpFrameUniforms::params[3]` bits.
pub const DP_FLAG_LIT: u32 = 1;
pub const DP_FLAG_TWO_SIDED: u32 = 2;
pub const DP_FLAG_BACKFACE_CULL: u32 = 4;

/// `DpDraw::flags` bits.
pub const DP_OCCUPIED: u32 = 1;
pub const DP_HAS_COLOR: u32 = 2;

/// `DpDraw` in dp.wgsl: one differential point in a slot of the DP storage buffer (64 B).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct DpDraw {
    /// x_p, model-local.
    pub position: [f32; 3],
    pub lambda_u: f32,
    /// û_p.
    pub dir_u: [f32; 3],
    /// ρ = λ_v / λ_u.
    pub rho: f32,
    /// v̂_p.
    pub dir_v: [f32; 3],
    /// RGBA8 as `pack4x8unorm` (r in the low byte); used when `DP_HAS_COLOR` is set.
    pub color: u32,
    /// Half extents (a, b) of r_p along û_p, v̂_p.
    pub half_extent: [f32; 2],
    /// `DP_OCCUPIED` | `DP_HAS_COLOR`; 0 is an empty slot.
    pub flags: u32,
    pub pad: u32,
}

const _: () = assert!(std::mem::size_of::<FrameUniforms>() == 336);
const _: () = assert!(std::mem::size_of::<GpuNode>() == 192);
const _: () = assert!(std::mem::size_of::<GpuPoint>() == 32);
const _: () = assert!(std::mem::size_of::<NodeDraw>() == 8);
const _: () = assert!(std::mem::size_of::<DrawState>() == 32);
const _: () = assert!(std::mem::size_of::<Tables>() == 256);
const _: () = assert!(std::mem::size_of::<QuasiSample>() == 32);
const _: () = assert!(std::mem::size_of::<DpFrameUniforms>() == 352);
const _: () = assert!(std::mem::size_of::<DpDraw>() == 64);
