//! GPU buffers of the renderer that change size: the node buffer (mirrors the node store's
//! slots, updated in place from its dirty list and grown by a GPU-side copy, never by
//! re-uploading the cut), the per-slot draw ranges and the generated-point buffer.

use cas_shaders::types::{GpuNode, GpuPoint, NodeDraw};
use wgpu::{Buffer, BufferUsages, Device, Queue};

use crate::render::node_store::NodeStore;

const NODE_BYTES: u64 = std::mem::size_of::<GpuNode>() as u64;
const POINT_BYTES: u64 = std::mem::size_of::<GpuPoint>() as u64;
const DRAW_BYTES: u64 = std::mem::size_of::<NodeDraw>() as u64;

fn buffer(device: &Device, label: &str, size: u64, usage: BufferUsages) -> Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage,
        mapped_at_creation: false,
    })
}

/// Node records and per-slot draw ranges, `capacity` slots each.
pub struct NodeBuffers {
    pub nodes: Buffer,
    pub draws: Buffer,
    pub capacity: u64,
}

impl NodeBuffers {
    pub fn new(device: &Device, capacity: u64) -> Self {
        let capacity = capacity.max(256);
        NodeBuffers {
            nodes: buffer(
                device,
                "cas nodes",
                capacity * NODE_BYTES,
                BufferUsages::STORAGE | BufferUsages::COPY_DST | BufferUsages::COPY_SRC,
            ),
            draws: buffer(
                device,
                "cas node draws",
                capacity * DRAW_BYTES,
                BufferUsages::STORAGE | BufferUsages::COPY_SRC,
            ),
            capacity,
        }
    }

    /// Uploads the store's dirty slots (runs of consecutive slots in one write each) and
    /// returns the bytes written and whether the buffers were reallocated (bind groups must
    /// then be rebuilt).
    pub fn sync(&mut self, device: &Device, queue: &Queue, store: &mut NodeStore) -> (u64, bool) {
        let mut grown = false;
        let needed = store.slot_count() as u64;
        if needed > self.capacity {
            let max_slots = device.limits().max_storage_buffer_binding_size / NODE_BYTES;
            let capacity = (self.capacity * 2).max(needed).min(max_slots.max(needed));
            let next = NodeBuffers::new(device, capacity);
            // Copy on the GPU, submitted now so it lands before the writes queued below.
            let mut encoder = device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(
                &self.nodes,
                0,
                &next.nodes,
                0,
                self.capacity * NODE_BYTES,
            );
            queue.submit([encoder.finish()]);
            *self = next;
            grown = true;
        }
        let dirty = store.take_dirty();
        let mut bytes = 0;
        let mut i = 0;
        while i < dirty.len() {
            let start = dirty[i];
            let mut end = start;
            while i + 1 < dirty.len() && dirty[i + 1] == end + 1 {
                i += 1;
                end += 1;
            }
            i += 1;
            let records: Vec<GpuNode> = (start..=end).map(|s| store.gpu_record(s)).collect();
            let data: &[u8] = bytemuck::cast_slice(&records);
            queue.write_buffer(&self.nodes, u64::from(start) * NODE_BYTES, data);
            bytes += data.len() as u64;
        }
        (bytes, grown)
    }
}

/// The generated points, `capacity` of them.
pub struct PointBuffer {
    pub points: Buffer,
    pub capacity: u64,
}

impl PointBuffer {
    pub fn new(device: &Device, capacity: u64) -> Self {
        let capacity = capacity.clamp(1024, max_points(device));
        PointBuffer {
            points: buffer(
                device,
                "cas points",
                capacity * POINT_BYTES,
                BufferUsages::STORAGE | BufferUsages::COPY_DST | BufferUsages::COPY_SRC,
            ),
            capacity,
        }
    }
}

/// Most points one binding of the point buffer can hold on this device.
pub fn max_points(device: &Device) -> u64 {
    let limits = device.limits();
    (limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size)
        / POINT_BYTES)
        .min(u64::from(u32::MAX))
}

pub fn point_bytes() -> u64 {
    POINT_BYTES
}
