//! Drawing a differential-point model in the page: on WebGPU the shared [`DpRenderer`]
//! (vertex pulling from a storage buffer, eq. 5.3 per pixel) into an offscreen texture egui
//! shows; on WebGL2 (no storage buffers in vertex shaders) or without wgpu, the
//! [`DpSoftwareRenderer`] draws the same quads with the same fragment function into an image
//! egui uploads. A frame is redrawn only when the camera, viewport or cut changed.

use std::sync::Arc;

use cas_client::egui_target::EguiTarget;
use cas_client::render::dp::{DpRenderSettings, DpRenderer, DpSoftwareRenderer};
use cas_protocol::dp::DpNode;
use cas_protocol::msg::Camera;
use egui::TextureId;

/// The GPU path's device handles.
pub struct DpGpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub egui: Arc<egui::mutex::RwLock<eframe::egui_wgpu::Renderer>>,
    pub format: wgpu::TextureFormat,
    pub msaa: u32,
}

struct GpuPath {
    gpu: DpGpu,
    renderer: DpRenderer,
    image: EguiTarget,
}

enum Path {
    Gpu(Box<GpuPath>),
    Cpu {
        software: DpSoftwareRenderer,
        texture: Option<egui::TextureHandle>,
    },
}

/// See the module docs.
pub struct DpPainter {
    path: Path,
    /// Primitive and shading; a change redraws.
    pub settings: DpRenderSettings,
    last: Option<(Camera, [u32; 2], u64, DpRenderSettings)>,
    pub frames_drawn: u64,
    /// DPs drawn in the last frame.
    pub drawn: u64,
}

impl DpPainter {
    /// The GPU path when `gpu` is given and the renderer can be made there, else software.
    pub fn new(gpu: Option<DpGpu>) -> Self {
        let path = match gpu {
            Some(gpu) => match DpRenderer::new(&gpu.device, &gpu.queue, gpu.format, gpu.msaa) {
                Ok(renderer) => Path::Gpu(Box::new(GpuPath {
                    gpu,
                    renderer,
                    image: EguiTarget::default(),
                })),
                Err(_) => Path::Cpu {
                    software: DpSoftwareRenderer::new(1),
                    texture: None,
                },
            },
            // One coverage sample: a page on the CPU has one thread.
            None => Path::Cpu {
                software: DpSoftwareRenderer::new(1),
                texture: None,
            },
        };
        DpPainter {
            path,
            settings: DpRenderSettings::default(),
            last: None,
            frames_drawn: 0,
            drawn: 0,
        }
    }

    pub fn is_gpu(&self) -> bool {
        matches!(self.path, Path::Gpu(_))
    }

    pub fn len(&self) -> usize {
        match &self.path {
            Path::Gpu(g) => g.renderer.store().len(),
            Path::Cpu { software, .. } => software.store().len(),
        }
    }

    /// Replaces the drawn DPs (only changed slots are uploaded on the GPU path).
    pub fn set_dps(&mut self, dps: &[DpNode], colors: Option<&[[u8; 3]]>) -> Result<(), String> {
        let result = match &mut self.path {
            Path::Gpu(g) => g.renderer.set_dps(dps, colors),
            Path::Cpu { software, .. } => software.set_dps(dps, colors),
        };
        result.map_err(|e| e.to_string())
    }

    /// The texture showing the view, redrawn when the camera, viewport or cut changed.
    pub fn draw(
        &mut self,
        ctx: &egui::Context,
        camera: &Camera,
        viewport_px: [u32; 2],
        cut_revision: u64,
    ) -> Option<TextureId> {
        let key = (*camera, viewport_px, cut_revision, self.settings.clone());
        let fresh = self.last.as_ref() != Some(&key);
        self.last = Some(key);
        match &mut self.path {
            Path::Gpu(g) => {
                let GpuPath {
                    gpu,
                    renderer,
                    image,
                } = g.as_mut();
                if fresh {
                    let target = image.ensure(&gpu.device, &gpu.egui, viewport_px, gpu.format)?;
                    let mut encoder = gpu.device.create_command_encoder(&Default::default());
                    let stats = renderer.render(
                        &mut encoder,
                        camera,
                        viewport_px,
                        &self.settings,
                        &target.view,
                    );
                    gpu.queue.submit([encoder.finish()]);
                    self.frames_drawn += 1;
                    self.drawn = stats.dps;
                }
                image.texture()
            }
            Path::Cpu { software, texture } => {
                if fresh || texture.is_none() {
                    let (image, stats) = software.render(camera, viewport_px, &self.settings);
                    let size = [image.width as usize, image.height as usize];
                    let color = egui::ColorImage::from_rgba_premultiplied(size, &image.rgba);
                    match texture {
                        Some(t) => t.set(color, egui::TextureOptions::NEAREST),
                        None => {
                            *texture = Some(ctx.load_texture(
                                "cas dp view",
                                color,
                                egui::TextureOptions::NEAREST,
                            ))
                        }
                    }
                    self.frames_drawn += 1;
                    self.drawn = stats.drawn;
                }
                texture.as_ref().map(egui::TextureHandle::id)
            }
        }
    }
}
