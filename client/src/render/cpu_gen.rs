//! The CPU generation path (§5.2.3: a client without usable compute generates the points
//! itself): the same per-node count from the camera as the GPU pass and the protocol's
//! reference generator, spread over all cores with rayon, producing the point records the
//! GPU draws (or the software rasteriser splats).

use cas_protocol::generate::{GeneratedPoint, SampleMode, generate_points};
use cas_protocol::msg::Camera;
use cas_protocol::point_count::points_for_extents;
use cas_protocol::prng::splitmix64;
use cas_protocol::view::{NodeBounds, ViewGeometry};
use cas_shaders::types::GpuPoint;
use rayon::prelude::*;

use super::node_store::{NodeStore, StoredNode};
use super::settings::{RenderSettings, Sampling};

/// Slots per rayon task: large enough to amortise the task, small enough to balance.
const SLOTS_PER_TASK: usize = 512;

/// Points the node gets this frame: 0 when culled, else Table 3.1 (as the GPU pass).
pub fn node_point_count(geometry: &ViewGeometry, bounds: &NodeBounds, backface_cull: bool) -> u32 {
    let visible = if backface_cull {
        geometry.visibility(bounds).is_visible()
    } else {
        geometry.sphere_in_frustum(bounds.center, bounds.radius())
    };
    if visible {
        points_for_extents(geometry.extents_px(bounds))
    } else {
        0
    }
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

/// WGSL `pack4x8unorm` of an RGB colour with alpha 1.
pub fn pack_color(c: glam::Vec3) -> u32 {
    let q = |x: f32| (0.5 + 255.0 * x.clamp(0.0, 1.0)) as u32;
    q(c.x) | (q(c.y) << 8) | (q(c.z) << 16) | (255 << 24)
}

pub fn to_gpu_point(p: &GeneratedPoint, slot: u32) -> GpuPoint {
    GpuPoint {
        position: p.position.to_array(),
        color: pack_color(p.color),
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
                let count = node_point_count(&geometry, &stored.bounds, settings.backface_cull);
                if count == 0 {
                    continue;
                }
                scratch.clear();
                generate_points(
                    &stored.node,
                    count,
                    node_sample_mode(settings, stored),
                    &mut scratch,
                );
                let slot = (chunk * SLOTS_PER_TASK + i) as u32;
                out.extend(scratch.iter().map(|p| to_gpu_point(p, slot)));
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
