//! The CPU generation path (§5.2.3: a client without usable compute generates the points
//! itself): the same per-node count from the camera as the GPU pass and the protocol's
//! reference generator, spread over all cores with rayon, producing the point records the
//! GPU draws (or the software rasteriser splats), each carrying its node's point-size scale.
//! Nodes past 4 px get more points by `cas_protocol::point_count::point_draw`, as on the GPU.

use cas_protocol::generate::{GeneratedPoint, SampleMode, generate_points};
use cas_protocol::msg::Camera;
use cas_protocol::point_count::{
    MAGNIFIED_DENSITY, MAX_MAGNIFIED_POINTS, MAX_POINT_SIZE_SCALE, PointDraw, point_draw,
    table_draw,
};
use cas_protocol::prng::splitmix64;
use cas_protocol::view::ViewGeometry;
use cas_shaders::types::{GpuPoint, POINT_SCALE_MAX, pack_point_scale};
use cas_shaders::types::{
    MAGNIFIED_DENSITY as WGSL_MAGNIFIED_DENSITY, MAX_MAGNIFIED_POINTS as WGSL_MAX_MAGNIFIED_POINTS,
};
use rayon::prelude::*;

use super::node_store::{NodeStore, StoredNode};
use super::settings::{RenderSettings, Sampling};

/// Slots per rayon task: large enough to amortise the task, small enough to balance.
const SLOTS_PER_TASK: usize = 512;

// The colour byte that carries the size scale must span the protocol's whole range.
const _: () = assert!(POINT_SCALE_MAX == MAX_POINT_SIZE_SCALE);
// cull.wgsl grows magnified nodes to the same count as the protocol.
const _: () = assert!(WGSL_MAX_MAGNIFIED_POINTS == MAX_MAGNIFIED_POINTS as f32);
const _: () = assert!(WGSL_MAGNIFIED_DENSITY == MAGNIFIED_DENSITY);

/// How the node is drawn this frame: `None` when culled, else its count and point-size
/// scale (`cas_protocol::point_count::point_draw`, as the GPU pass; Table 3.1 at the base
/// size for every node when `settings.grow_magnified_points` is off).
pub fn node_draw(
    geometry: &ViewGeometry,
    stored: &StoredNode,
    settings: &RenderSettings,
) -> Option<PointDraw> {
    let bounds = &stored.bounds;
    let visible = if settings.backface_cull {
        geometry.visibility(bounds).is_visible()
    } else {
        geometry.sphere_in_frustum(bounds.center, bounds.radius())
    };
    if !visible {
        return None;
    }
    let extents = geometry.extents_px(bounds);
    Some(if settings.grow_magnified_points {
        point_draw(extents)
    } else {
        table_draw(extents)
    })
}

/// The sampling mode of one node: quasi is shared; pseudo mixes the frame seed and node id.
pub fn node_sample_mode(settings: &RenderSettings, node: &StoredNode) -> SampleMode {
    match settings.sampling {
        Sampling::Quasi => SampleMode::Quasi,
        Sampling::Pseudo => SampleMode::Pseudo {
            seed: splitmix64(settings.seed ^ splitmix64(node.id.0)),
        },
    }
}

/// WGSL `pack4x8unorm` of an RGB colour; the fourth byte is the point-size scale
/// (`cas_shaders::types::pack_point_scale`), as sprite.wgsl's `pack_point_color`.
pub fn pack_color(c: glam::Vec3, size_scale: f32) -> u32 {
    let q = |x: f32| (0.5 + 255.0 * x.clamp(0.0, 1.0)) as u32;
    q(c.x) | (q(c.y) << 8) | (q(c.z) << 16) | (pack_point_scale(size_scale) << 24)
}

/// The record the GPU draws for a generated point of the node in `slot`, drawn `size_scale`
/// times the base point size.
pub fn to_gpu_point(p: &GeneratedPoint, slot: u32, size_scale: f32) -> GpuPoint {
    GpuPoint {
        position: p.position.to_array(),
        color: pack_color(p.color, size_scale),
        normal: p.normal.to_array(),
        slot,
    }
}

/// Every point of the visible cut for this camera, in slot order.
pub fn generate_gpu_points(
    store: &NodeStore,
    camera: &Camera,
    viewport_px: [u32; 2],
    settings: &RenderSettings,
) -> Vec<GpuPoint> {
    let geometry = ViewGeometry::new(camera, viewport_px);
    let chunks: Vec<Vec<GpuPoint>> = store
        .slots()
        .par_chunks(SLOTS_PER_TASK)
        .enumerate()
        .map(|(chunk, slots)| {
            let mut out = Vec::new();
            let mut scratch = Vec::new();
            for (i, stored) in slots.iter().enumerate() {
                let Some(stored) = stored else { continue };
                let Some(draw) = node_draw(&geometry, stored, settings) else {
                    continue;
                };
                scratch.clear();
                generate_points(
                    &stored.node,
                    draw.count,
                    node_sample_mode(settings, stored),
                    &mut scratch,
                );
                let slot = (chunk * SLOTS_PER_TASK + i) as u32;
                out.extend(
                    scratch
                        .iter()
                        .map(|p| to_gpu_point(p, slot, draw.size_scale)),
                );
            }
            out
        })
        .collect();
    let total = chunks.iter().map(Vec::len).sum();
    let mut points = Vec::with_capacity(total);
    for c in chunks {
        points.extend(c);
    }
    points
}
