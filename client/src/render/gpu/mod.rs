//! The wgpu renderer: knows no UI and no network. It owns the [`NodeStore`] and its GPU
//! mirror; each [`Renderer::render`] uploads only the slots that changed, then either expands
//! every visible node into points in a compute pass (count from the camera, atomic
//! allocation, indirect draw) or draws points the CPU generated and uploaded, or one of the
//! node inspection views; points are 1.8 px squares (nodes past 4 px on screen get more of
//! them, by `cas_protocol::point_count::point_draw`), depth-tested, shaded and multisampled.

mod buffers;
mod pipelines;
mod readback;
mod stats;

use cas_protocol::msg::Camera;
use cas_shaders::types::{DrawState, GpuPoint, Tables};
use wgpu::util::DeviceExt;
use wgpu::{BindGroup, Buffer, BufferUsages, Device, Queue, TextureFormat, TextureView};

use super::RenderError;
use super::cpu_gen;
use super::frame::FrameAttachments;
use super::node_store::NodeStore;
use super::settings::{Generation, RenderMode, RenderSettings};
use super::uniforms::frame_uniforms;
use buffers::{NodeBuffers, PointBuffer, max_points};
use pipelines::{PULL_VERTICES, Pipelines};
pub use stats::{FrameStats, map_blocking};

const WORKGROUP: u64 = 64;

struct BindGroups {
    generate: BindGroup,
    pull: BindGroup,
    points: BindGroup,
    nodes: BindGroup,
}

/// What the draw needs from the generation step.
struct Generated {
    cpu_count: Option<u32>,
    points_group: BindGroup,
    nodes_group: BindGroup,
    slots: u32,
}

/// See the module docs.
pub struct Renderer {
    device: Device,
    queue: Queue,
    format: TextureFormat,
    msaa: u32,
    pipelines: Pipelines,
    store: NodeStore,
    frame: Buffer,
    tables: Buffer,
    quasi: Buffer,
    nodes: NodeBuffers,
    points: PointBuffer,
    state: Buffer,
    bind_groups: Option<BindGroups>,
    attachments: FrameAttachments,
    stats: stats::StatsReadback,
    last: FrameStats,
}

impl Renderer {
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
        let mut tables = Tables::default();
        for a1 in 1..=4u32 {
            for a2 in 1..=4u32 {
                for a3 in 1..=4u32 {
                    let i = ((a1 - 1) * 16 + (a2 - 1) * 4 + (a3 - 1)) as usize;
                    tables.counts[i] = cas_protocol::point_count::points_for_extents([
                        a1 as f32, a2 as f32, a3 as f32,
                    ]);
                }
            }
        }
        let quasi: Vec<[f32; 8]> = cas_protocol::generate::unit_sample::quasi_table()
            .iter()
            .map(|s| s.to_array())
            .collect();
        let init = |label: &str, contents: &[u8], usage: BufferUsages| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        Ok(Renderer {
            pipelines: Pipelines::new(device, format, msaa),
            frame: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cas frame"),
                size: std::mem::size_of::<cas_shaders::types::FrameUniforms>() as u64,
                usage: BufferUsages::UNIFORM | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            tables: init(
                "cas tables",
                bytemuck::bytes_of(&tables),
                BufferUsages::UNIFORM,
            ),
            quasi: init(
                "cas quasi",
                bytemuck::cast_slice(&quasi),
                BufferUsages::STORAGE,
            ),
            nodes: NodeBuffers::new(device, 4096),
            points: PointBuffer::new(device, 1 << 20),
            state: init(
                "cas draw state",
                bytemuck::bytes_of(&DrawState::default()),
                BufferUsages::STORAGE
                    | BufferUsages::INDIRECT
                    | BufferUsages::COPY_SRC
                    | BufferUsages::COPY_DST,
            ),
            stats: stats::StatsReadback::new(device),
            bind_groups: None,
            attachments: FrameAttachments::default(),
            store: NodeStore::new(),
            last: FrameStats::default(),
            device: device.clone(),
            queue: queue.clone(),
            format,
            msaa,
        })
    }

    /// The nodes drawn; changes reach the GPU at the next render.
    pub fn nodes(&mut self) -> &mut NodeStore {
        &mut self.store
    }

    pub fn store(&self) -> &NodeStore {
        &self.store
    }

    pub fn format(&self) -> TextureFormat {
        self.format
    }

    pub fn msaa(&self) -> u32 {
        self.msaa
    }

    /// Statistics of the last encoded frame (GPU counters once read back).
    pub fn last_stats(&self) -> FrameStats {
        self.last
    }

    pub fn point_capacity(&self) -> u64 {
        self.points.capacity
    }

    /// Grows the point buffer to hold `points` (up to the device's limit).
    pub fn reserve_points(&mut self, points: u64) {
        if points > self.points.capacity && self.points.capacity < max_points(&self.device) {
            self.points = PointBuffer::new(&self.device, points + points / 4);
            self.bind_groups = None;
        }
    }

    fn bind_groups(&mut self) -> &BindGroups {
        let device = &self.device;
        let (frame, nodes, points) = (&self.frame, &self.nodes, &self.points);
        let (tables, state, quasi, p) = (&self.tables, &self.state, &self.quasi, &self.pipelines);
        self.bind_groups.get_or_insert_with(|| {
            let group = |layout, buffers: &[&Buffer]| {
                let entries: Vec<wgpu::BindGroupEntry> = buffers
                    .iter()
                    .enumerate()
                    .map(|(i, b)| wgpu::BindGroupEntry {
                        binding: i as u32,
                        resource: b.as_entire_binding(),
                    })
                    .collect();
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: None,
                    layout,
                    entries: &entries,
                })
            };
            BindGroups {
                generate: group(
                    &p.generate_layout,
                    &[
                        frame,
                        tables,
                        &nodes.nodes,
                        &nodes.draws,
                        &points.points,
                        state,
                        quasi,
                    ],
                ),
                points: group(&p.points_layout, &[frame, &points.points, &nodes.nodes]),
                pull: group(&p.pull_layout, &[frame, tables, &nodes.nodes, quasi]),
                nodes: group(&p.nodes_layout, &[frame, &nodes.nodes, &nodes.draws]),
            }
        })
    }

    /// Encodes only the point generation of a frame (node upload, then the compute pass or
    /// the CPU points' upload), without drawing: what the generation benchmark times.
    pub fn generate(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) {
        let viewport_px = viewport_px.map(|v| v.max(1));
        self.encode_generation(encoder, camera, viewport_px, settings);
        self.stats.encode_copy(encoder, &self.state);
    }

    /// Encodes one frame into `target` (a `viewport_px`-sized view of the renderer's format).
    /// Call [`Renderer::after_submit`] once the encoder is submitted.
    pub fn render(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
        target: &TextureView,
    ) {
        let viewport_px = viewport_px.map(|v| v.max(1));
        let Generated {
            cpu_count,
            points_group,
            nodes_group,
            slots,
        } = self.encode_generation(encoder, camera, viewport_px, settings);
        self.encode_draw(
            encoder,
            viewport_px,
            settings,
            target,
            cpu_count,
            &points_group,
            &nodes_group,
            slots,
        );
        self.stats.encode_copy(encoder, &self.state);
    }

    fn encode_generation(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) -> Generated {
        let (node_bytes, grown) = self.nodes.sync(&self.device, &self.queue, &mut self.store);
        if grown {
            self.bind_groups = None;
        }
        let mut stats = FrameStats {
            nodes: self.store.len() as u64,
            slots: self.store.slot_count() as u64,
            uploaded_node_bytes: node_bytes,
            ..FrameStats::default()
        };
        let gpu_points =
            settings.mode == RenderMode::Points && settings.generation == Generation::Gpu;
        let mut cpu_count = None;
        if settings.mode == RenderMode::Points && settings.generation == Generation::Cpu {
            let points: Vec<GpuPoint> =
                cpu_gen::generate_gpu_points(&self.store, camera, viewport_px, settings);
            self.reserve_points(points.len() as u64);
            let n = points.len().min(self.points.capacity as usize);
            let data: &[u8] = bytemuck::cast_slice(&points[..n]);
            if !data.is_empty() {
                self.queue.write_buffer(&self.points.points, 0, data);
            }
            stats.uploaded_point_bytes = data.len() as u64;
            stats.generated_points = Some(points.len() as u64);
            cpu_count = Some(n as u32);
        }
        let slots = self.store.slot_count() as u32;
        let uniforms = frame_uniforms(
            camera,
            viewport_px,
            settings,
            slots,
            self.points.capacity as u32,
            gpu_points,
        );
        // Staged through the encoder so several renders per submission stay ordered.
        let staging = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: None,
                contents: bytemuck::bytes_of(&uniforms),
                usage: BufferUsages::COPY_SRC,
            });
        encoder.copy_buffer_to_buffer(&staging, 0, &self.frame, 0, staging.size());
        encoder.clear_buffer(&self.state, 0, None);
        let groups_needed = u64::from(slots).div_ceil(WORKGROUP);
        let max_x = u64::from(
            self.device
                .limits()
                .max_compute_workgroups_per_dimension
                .max(1),
        );
        let (gx, gy) = (groups_needed.min(max_x), groups_needed.div_ceil(max_x));
        let bind = self.bind_groups();
        let pulling = settings.generation == Generation::VertexPulling;
        let (generate_group, points_group, nodes_group) = (
            bind.generate.clone(),
            if pulling {
                bind.pull.clone()
            } else {
                bind.points.clone()
            },
            bind.nodes.clone(),
        );
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &generate_group, &[]);
            if gx > 0 {
                pass.set_pipeline(&self.pipelines.generate);
                pass.dispatch_workgroups(gx as u32, gy as u32, 1);
            }
            pass.set_pipeline(&self.pipelines.finalize);
            pass.dispatch_workgroups(1, 1, 1);
        }
        self.last = stats;
        Generated {
            cpu_count,
            points_group,
            nodes_group,
            slots,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn encode_draw(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
        target: &TextureView,
        cpu_count: Option<u32>,
        points_group: &BindGroup,
        nodes_group: &BindGroup,
        slots: u32,
    ) {
        let (msaa_color, depth) =
            self.attachments
                .views(&self.device, viewport_px, self.format, self.msaa);
        {
            let mut pass = super::frame::begin_frame_pass(
                encoder,
                "cas frame",
                target,
                msaa_color.as_ref(),
                &depth,
                settings.background,
            );
            match self.pipelines.node_view(settings.mode) {
                None if settings.generation == Generation::VertexPulling => {
                    pass.set_pipeline(&self.pipelines.pull);
                    pass.set_bind_group(0, points_group, &[]);
                    pass.draw(0..PULL_VERTICES, 0..slots);
                }
                None => {
                    pass.set_pipeline(&self.pipelines.points);
                    pass.set_bind_group(0, points_group, &[]);
                    match cpu_count {
                        Some(n) => pass.draw(0..4, 0..n),
                        None => pass.draw_indirect(&self.state, 0),
                    }
                }
                Some((pipeline, vertices)) => {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, nodes_group, &[]);
                    pass.draw(0..vertices, 0..slots);
                }
            }
        }
    }
}
