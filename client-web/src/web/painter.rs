//! Drawing the view into an egui texture, two ways. On WebGPU the shared wgpu [`Renderer`]
//! draws into an offscreen texture egui shows (compute-shader point generation, or CPU
//! generation uploaded). WebGL2 has no compute shaders and no storage buffers, which the
//! renderer's pipelines need, so there the CPU generates the points and the software
//! rasteriser splats them into an image that egui uploads as a texture. Either way a frame is
//! only redrawn when the camera, viewport, settings or cut changed.

use std::sync::Arc;

use cas_client::egui_target::EguiTarget;
use cas_client::render::{
    Generation, NodeStore, RenderSettings, Renderer, Sampling, SoftwareRenderer,
};
use cas_protocol::msg::Camera;
use egui::TextureId;

use super::dp_painter::DpGpu;
use crate::params::PathChoice;

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The graphics API egui (and the view) draws with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    WebGpu,
    WebGl2,
    /// No wgpu state: nothing but the CPU.
    Cpu,
}

impl Backend {
    pub fn label(self) -> &'static str {
        match self {
            Backend::WebGpu => "WebGPU",
            Backend::WebGl2 => "WebGL2",
            Backend::Cpu => "CPU",
        }
    }
}

/// What is drawn this frame's texture from.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FrameKey {
    camera: Camera,
    viewport_px: [u32; 2],
    settings: RenderSettings,
    cut_revision: u64,
}

struct GpuView {
    device: wgpu::Device,
    queue: wgpu::Queue,
    egui: Arc<egui::mutex::RwLock<eframe::egui_wgpu::Renderer>>,
    renderer: Renderer,
    image: EguiTarget,
    msaa: u32,
}

struct CpuView {
    software: SoftwareRenderer,
    texture: Option<egui::TextureHandle>,
}

enum Kind {
    Gpu(Box<GpuView>),
    Cpu(CpuView),
}

/// See the module docs.
pub struct ViewPainter {
    kind: Kind,
    pub backend: Backend,
    pub adapter: String,
    /// Why the CPU path is used, when it is.
    pub cpu_reason: Option<String>,
    last: Option<FrameKey>,
    pub frames_drawn: u64,
    /// Points of the last frame: the CPU path's count, or the GPU's counters read back a
    /// frame or more later.
    pub points_drawn: u64,
    /// A GPU frame was drawn whose counters have not been read back yet.
    pub awaiting_counters: bool,
}

/// Whether the device can run the renderer's compute and storage-buffer pipelines.
fn runs_gpu_generation(adapter: &wgpu::Adapter, device: &wgpu::Device) -> Result<(), String> {
    let flags = adapter.get_downlevel_capabilities().flags;
    if !flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
        return Err("no compute shaders".into());
    }
    let storage = device.limits().max_storage_buffers_per_shader_stage;
    if storage < 5 {
        return Err(format!("{storage} storage buffers per stage, 5 needed"));
    }
    Ok(())
}

impl ViewPainter {
    pub fn new(cc: &eframe::CreationContext<'_>, choice: PathChoice, msaa: Option<u32>) -> Self {
        let cpu = |backend, adapter, why: String| ViewPainter {
            kind: Kind::Cpu(CpuView {
                software: SoftwareRenderer::new(),
                texture: None,
            }),
            backend,
            adapter,
            cpu_reason: Some(why),
            last: None,
            frames_drawn: 0,
            points_drawn: 0,
            awaiting_counters: false,
        };
        let Some(rs) = cc.wgpu_render_state.as_ref() else {
            return cpu(Backend::Cpu, "none".into(), "no wgpu device".into());
        };
        let info = rs.adapter.get_info();
        let backend = match info.backend {
            wgpu::Backend::BrowserWebGpu => Backend::WebGpu,
            _ => Backend::WebGl2,
        };
        let adapter = if info.name.is_empty() {
            info.backend.to_str().to_owned()
        } else {
            info.name.clone()
        };
        match choice {
            PathChoice::Cpu => return cpu(backend, adapter, "asked for (?cpu=1)".into()),
            // A software adapter (Dawn on SwiftShader) runs the compute pass and the
            // multisampled quads tens of times slower than the CPU path does the same frame.
            PathChoice::Auto if info.device_type == wgpu::DeviceType::Cpu => {
                return cpu(
                    backend,
                    adapter,
                    format!(
                        "{}: software adapter, the CPU path is faster (?gpu=1 forces the GPU one)",
                        backend.label()
                    ),
                );
            }
            PathChoice::Auto | PathChoice::Gpu => {}
        }
        if let Err(why) = runs_gpu_generation(&rs.adapter, &rs.device) {
            return cpu(backend, adapter, format!("{}: {why}", backend.label()));
        }
        let caps = rs.adapter.get_texture_format_features(FORMAT);
        let msaa = match msaa {
            Some(1) => 1,
            _ if caps.flags.sample_count_supported(4) => 4,
            _ => 1,
        };
        match Renderer::new(&rs.device, &rs.queue, FORMAT, msaa) {
            Ok(renderer) => ViewPainter {
                kind: Kind::Gpu(Box::new(GpuView {
                    device: rs.device.clone(),
                    queue: rs.queue.clone(),
                    egui: rs.renderer.clone(),
                    renderer,
                    image: EguiTarget::default(),
                    msaa,
                })),
                backend,
                adapter,
                cpu_reason: None,
                last: None,
                frames_drawn: 0,
                points_drawn: 0,
                awaiting_counters: false,
            },
            Err(e) => cpu(backend, adapter, format!("renderer: {e}")),
        }
    }

    /// `"gpu"` or `"cpu"` for the settings' generation on this painter.
    pub fn generation(&self, settings: &RenderSettings) -> &'static str {
        match (&self.kind, settings.generation) {
            (Kind::Gpu(_), Generation::Gpu) => "gpu",
            _ => "cpu",
        }
    }

    pub fn is_gpu(&self) -> bool {
        matches!(self.kind, Kind::Gpu(_))
    }

    /// The device handles a differential-point painter draws with, on the GPU path.
    pub fn dp_gpu(&self) -> Option<DpGpu> {
        match &self.kind {
            Kind::Gpu(g) => Some(DpGpu {
                device: g.device.clone(),
                queue: g.queue.clone(),
                egui: g.egui.clone(),
                format: FORMAT,
                msaa: g.msaa,
            }),
            Kind::Cpu(_) => None,
        }
    }

    pub fn store(&mut self) -> &mut NodeStore {
        match &mut self.kind {
            Kind::Gpu(g) => g.renderer.nodes(),
            Kind::Cpu(c) => c.software.nodes(),
        }
    }

    pub fn node_count(&self) -> usize {
        match &self.kind {
            Kind::Gpu(g) => g.renderer.store().len(),
            Kind::Cpu(c) => c.software.store().len(),
        }
    }

    /// The texture showing the view; redrawn only when something it depends on changed.
    pub fn draw(
        &mut self,
        ctx: &egui::Context,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &RenderSettings,
        cut_revision: u64,
    ) -> Option<TextureId> {
        let key = FrameKey {
            camera: *camera,
            viewport_px,
            settings: *settings,
            cut_revision,
        };
        let fresh = self.last != Some(key) || settings.sampling == Sampling::Pseudo;
        if fresh {
            self.last = Some(key);
        }
        match &mut self.kind {
            Kind::Gpu(g) => {
                if fresh {
                    draw_gpu(g, camera, viewport_px, settings);
                    self.frames_drawn += 1;
                    self.awaiting_counters = true;
                }
                if let Ok(Some(s)) = g.renderer.poll_stats(false) {
                    self.points_drawn = s.drawn_points.unwrap_or(0);
                    self.awaiting_counters = false;
                }
                g.image.texture()
            }
            Kind::Cpu(c) => {
                if fresh || c.texture.is_none() {
                    let (image, points) = c.software.render(camera, viewport_px, settings);
                    let size = [image.width as usize, image.height as usize];
                    let color = egui::ColorImage::from_rgba_premultiplied(size, &image.rgba);
                    match &mut c.texture {
                        Some(t) => t.set(color, egui::TextureOptions::NEAREST),
                        None => {
                            c.texture = Some(ctx.load_texture(
                                "cas view",
                                color,
                                egui::TextureOptions::NEAREST,
                            ))
                        }
                    }
                    self.frames_drawn += 1;
                    self.points_drawn = points;
                }
                c.texture.as_ref().map(egui::TextureHandle::id)
            }
        }
    }
}

/// Encodes and submits one frame into the offscreen target; its counters come back later.
fn draw_gpu(g: &mut GpuView, camera: &Camera, viewport_px: [u32; 2], settings: &RenderSettings) {
    let Some(target) = g.image.ensure(&g.device, &g.egui, viewport_px, FORMAT) else {
        return;
    };
    let mut encoder = g.device.create_command_encoder(&Default::default());
    g.renderer
        .render(&mut encoder, camera, viewport_px, settings, &target.view);
    g.queue.submit([encoder.finish()]);
    g.renderer.after_submit();
}
