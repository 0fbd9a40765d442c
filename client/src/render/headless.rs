//! Headless rendering: a wgpu device without a window (any adapter, lavapipe included), the
//! GPU renderer drawing into an offscreen target, and one [`Backend`] choice that also covers
//! the software rasteriser, so tools and tests always get an image.

use cas_protocol::msg::Camera;
use wgpu::{Adapter, Device, Queue, TextureFormat};

use super::RenderError;
use super::gpu::{FrameStats, Renderer};
use super::image::RenderedImage;
use super::node_store::NodeStore;
use super::settings::{Generation, RenderSettings};
use super::software::SoftwareRenderer;
use super::target::OffscreenTarget;

/// Format of offscreen images: linear RGBA8, read back unchanged.
pub const OFFSCREEN_FORMAT: TextureFormat = TextureFormat::Rgba8Unorm;

/// An adapter, device and queue opened without a surface.
pub struct GpuContext {
    pub adapter: Adapter,
    pub device: Device,
    pub queue: Queue,
}

impl GpuContext {
    /// Opens the default adapter (`WGPU_BACKEND` etc. are honoured) with its own limits, so
    /// large point buffers fit.
    pub fn new_headless() -> Result<Self, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("cas headless"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(GpuContext {
            adapter,
            device,
            queue,
        })
    }

    /// "name (backend, device type)".
    pub fn describe(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }

    /// 4 when the adapter can multisample the offscreen format 4×, else 1.
    pub fn best_msaa(&self) -> u32 {
        let f = self.adapter.get_texture_format_features(OFFSCREEN_FORMAT);
        if f.flags.sample_count_supported(4) {
            4
        } else {
            1
        }
    }
}

/// Where a headless frame is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// GPU generation and drawing.
    Gpu,
    /// CPU generation, GPU drawing.
    Cpu,
    /// CPU generation and CPU splatting; no adapter needed.
    Software,
}

/// The GPU renderer bound to an offscreen target of the last requested size.
pub struct HeadlessGpu {
    pub context: GpuContext,
    pub renderer: Renderer,
    target: Option<OffscreenTarget>,
}

impl HeadlessGpu {
    pub fn new() -> Result<Self, RenderError> {
        let context = GpuContext::new_headless()?;
        let msaa = context.best_msaa();
        let renderer = Renderer::new(&context.device, &context.queue, OFFSCREEN_FORMAT, msaa)?;
        Ok(HeadlessGpu {
            context,
            renderer,
            target: None,
        })
    }

    /// Renders, reads the counters (re-rendering once the point buffer has grown when the
    /// first try overflowed) and reads the image back.
    pub fn render_image(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) -> Result<(RenderedImage, FrameStats), RenderError> {
        let size = viewport_px.map(|v| v.max(1));
        if self.target.as_ref().is_none_or(|t| t.size != size) {
            self.target = Some(OffscreenTarget::new(
                &self.context.device,
                size,
                OFFSCREEN_FORMAT,
            ));
        }
        let Some(target) = &self.target else {
            return Err(RenderError::Gpu("no target".into()));
        };
        let mut stats = FrameStats::default();
        let mut node_bytes = 0;
        for _ in 0..3 {
            let mut encoder = self
                .context
                .device
                .create_command_encoder(&Default::default());
            self.renderer
                .render(&mut encoder, camera, size, settings, &target.view);
            self.context.queue.submit([encoder.finish()]);
            self.renderer.after_submit();
            stats = self
                .renderer
                .poll_stats(true)?
                .unwrap_or_else(|| self.renderer.last_stats());
            // A retry after growing the point buffer uploads no nodes; report the frame's total.
            node_bytes += stats.uploaded_node_bytes;
            stats.uploaded_node_bytes = node_bytes;
            if !stats.overflowed {
                break;
            }
        }
        Ok((
            target.read(&self.context.device, &self.context.queue)?,
            stats,
        ))
    }
}

/// One of the three backends behind a common interface.
pub enum HeadlessRenderer {
    Gpu {
        gpu: Box<HeadlessGpu>,
        generation: Generation,
    },
    Software(SoftwareRenderer),
}

impl HeadlessRenderer {
    /// Opens `backend`; a GPU backend without an adapter is an error (callers may fall back
    /// to [`Backend::Software`]).
    pub fn new(backend: Backend) -> Result<Self, RenderError> {
        Ok(match backend {
            Backend::Gpu => HeadlessRenderer::Gpu {
                gpu: Box::new(HeadlessGpu::new()?),
                generation: Generation::Gpu,
            },
            Backend::Cpu => HeadlessRenderer::Gpu {
                gpu: Box::new(HeadlessGpu::new()?),
                generation: Generation::Cpu,
            },
            Backend::Software => HeadlessRenderer::Software(SoftwareRenderer::new()),
        })
    }

    pub fn nodes(&mut self) -> &mut NodeStore {
        match self {
            HeadlessRenderer::Gpu { gpu, .. } => gpu.renderer.nodes(),
            HeadlessRenderer::Software(s) => s.nodes(),
        }
    }

    /// Adapter description, or "software".
    pub fn describe(&self) -> String {
        match self {
            HeadlessRenderer::Gpu { gpu, .. } => gpu.context.describe(),
            HeadlessRenderer::Software(_) => "software rasteriser".into(),
        }
    }

    pub fn render_image(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
    ) -> Result<(RenderedImage, FrameStats), RenderError> {
        match self {
            HeadlessRenderer::Gpu { gpu, generation } => {
                let settings = RenderSettings {
                    generation: *generation,
                    ..*settings
                };
                gpu.render_image(camera, viewport_px, &settings)
            }
            HeadlessRenderer::Software(s) => {
                let nodes = s.store().len() as u64;
                let (image, points) = s.render(camera, viewport_px, settings);
                Ok((
                    image,
                    FrameStats {
                        nodes,
                        generated_points: Some(points),
                        drawn_points: Some(points),
                        ..Default::default()
                    },
                ))
            }
        }
    }
}
