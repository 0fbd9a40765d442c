//! The wgpu DP renderer: one pipeline (primitive and output are uniforms), the DP records in
//! a storage buffer mirrored from a [`DpStore`] (only dirty slots are written; growth copies
//! the old buffer on the GPU instead of re-uploading), and a draw of four strip vertices per
//! slot pulled from that buffer by instance index.

use cas_protocol::dp::DpNode;
use cas_protocol::msg::Camera;
use cas_shaders::types::{DpDraw, DpFrameUniforms};
use wgpu::util::DeviceExt;
use wgpu::{BindGroup, BindGroupLayout, Buffer, BufferUsages, Device, Queue, RenderPipeline};
use wgpu::{TextureFormat, TextureView};

use super::geometry::{DpView, frame_uniforms};
use super::pipeline::build_pipeline;
use super::store::{DpStore, DpStoreError};
use super::{DpFrameStats, DpRenderSettings};
use crate::render::RenderError;
use crate::render::frame::FrameAttachments;

const RECORD_BYTES: u64 = std::mem::size_of::<DpDraw>() as u64;

/// See the module docs.
pub struct DpRenderer {
    device: Device,
    queue: Queue,
    format: TextureFormat,
    msaa: u32,
    layout: BindGroupLayout,
    pipeline: RenderPipeline,
    frame: Buffer,
    records: Buffer,
    capacity: u64,
    bind_group: Option<BindGroup>,
    attachments: FrameAttachments,
    store: DpStore,
    last: DpFrameStats,
}

fn record_buffer(device: &Device, capacity: u64) -> Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("cas dp records"),
        size: capacity.max(1) * RECORD_BYTES,
        usage: BufferUsages::STORAGE | BufferUsages::COPY_DST | BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl DpRenderer {
    /// A renderer drawing into `format` targets with `msaa` samples (1 or 4).
    pub fn new(
        device: &Device,
        queue: &Queue,
        format: TextureFormat,
        msaa: u32,
    ) -> Result<Self, RenderError> {
        if !matches!(msaa, 1 | 4) {
            return Err(RenderError::Msaa(msaa));
        }
        let (layout, pipeline) = build_pipeline(device, format, msaa);
        let capacity = 1024;
        Ok(DpRenderer {
            frame: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cas dp frame"),
                size: std::mem::size_of::<DpFrameUniforms>() as u64,
                usage: BufferUsages::UNIFORM | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            records: record_buffer(device, capacity),
            capacity,
            bind_group: None,
            attachments: FrameAttachments::default(),
            store: DpStore::new(),
            last: DpFrameStats::default(),
            device: device.clone(),
            queue: queue.clone(),
            format,
            msaa,
            layout,
            pipeline,
        })
    }

    pub fn format(&self) -> TextureFormat {
        self.format
    }

    pub fn msaa(&self) -> u32 {
        self.msaa
    }

    /// The DPs drawn; slot changes reach the GPU at the next render.
    pub fn dps(&mut self) -> &mut DpStore {
        &mut self.store
    }

    pub fn store(&self) -> &DpStore {
        &self.store
    }

    /// Replaces the drawn set (see [`DpStore::set_dps`]: unchanged slots are not uploaded).
    pub fn set_dps(
        &mut self,
        dps: &[DpNode],
        colors: Option<&[[u8; 3]]>,
    ) -> Result<(), DpStoreError> {
        self.store.set_dps(dps, colors)
    }

    pub fn last_stats(&self) -> DpFrameStats {
        self.last
    }

    /// Most slots one binding of the record buffer can hold on this device (2 M DPs at the
    /// default 128 MiB limit).
    pub fn max_slots(&self) -> u64 {
        let limits = self.device.limits();
        limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
            / RECORD_BYTES
    }

    /// Grows the record buffer to the store's slot count (up to [`Self::max_slots`]; slots
    /// beyond are not drawn) and writes the dirty slots (runs of consecutive slots in one
    /// write each); returns the bytes written.
    fn sync(&mut self) -> u64 {
        let needed = (self.store.slot_count() as u64).min(self.max_slots());
        if needed > self.capacity {
            let capacity = (self.capacity * 2).clamp(needed, self.max_slots());
            let next = record_buffer(&self.device, capacity);
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(&self.records, 0, &next, 0, self.capacity * RECORD_BYTES);
            // Submitted now so the copy lands before the writes queued below.
            self.queue.submit([encoder.finish()]);
            self.records = next;
            self.capacity = capacity;
            self.bind_group = None;
        }
        let mut dirty = self.store.take_dirty();
        dirty.retain(|&slot| u64::from(slot) < self.capacity);
        let records = self.store.records();
        let mut bytes = 0;
        let mut i = 0;
        while i < dirty.len() {
            let start = dirty[i] as usize;
            let mut end = start;
            while i + 1 < dirty.len() && dirty[i + 1] as usize == end + 1 {
                i += 1;
                end += 1;
            }
            i += 1;
            let data: &[u8] = bytemuck::cast_slice(&records[start..=end]);
            self.queue
                .write_buffer(&self.records, start as u64 * RECORD_BYTES, data);
            bytes += data.len() as u64;
        }
        bytes
    }

    /// Encodes one frame into `target` (a `viewport_px`-sized view of the renderer's format):
    /// uploads the changed slots, clears colour and depth, draws every slot.
    pub fn render(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &DpRenderSettings,
        target: &TextureView,
    ) -> DpFrameStats {
        let viewport_px = viewport_px.map(|v| v.max(1));
        let uploaded_bytes = self.sync();
        let slots = (self.store.slot_count() as u64).min(self.capacity) as u32;
        let uniforms = frame_uniforms(&DpView::new(camera, viewport_px), slots, settings);
        // Staged through the encoder so several renders per submission stay ordered.
        let staging = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: bytemuck::bytes_of(&uniforms),
                usage: BufferUsages::COPY_SRC,
            });
        encoder.copy_buffer_to_buffer(&staging, 0, &self.frame, 0, staging.size());
        let (msaa_color, depth) =
            self.attachments
                .views(&self.device, viewport_px, self.format, self.msaa);
        let (device, layout, frame, records) =
            (&self.device, &self.layout, &self.frame, &self.records);
        let bind_group = self
            .bind_group
            .get_or_insert_with(|| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("cas dp"),
                    layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: frame.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: records.as_entire_binding(),
                        },
                    ],
                })
            })
            .clone();
        {
            let mut pass = crate::render::frame::begin_frame_pass(
                encoder,
                "cas dp frame",
                target,
                msaa_color.as_ref(),
                &depth,
                settings.background,
            );
            if slots > 0 {
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.draw(0..4, 0..slots);
            }
        }
        self.last = DpFrameStats {
            dps: self.store.len() as u64,
            drawn: u64::from(slots),
            uploaded_bytes,
            frame_ms: 0.0,
        };
        self.last
    }
}
