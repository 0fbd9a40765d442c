//! An offscreen render target shown inside egui as a native wgpu texture. The desktop viewer
//! and the web page both draw the renderer's image this way; the texture is registered once and
//! re-pointed at a new target when the viewport size changes.

use std::sync::Arc;

use eframe::egui_wgpu;
use egui::TextureId;

use crate::render::OffscreenTarget;

/// The renderer's offscreen image and its egui texture id.
#[derive(Default)]
pub struct EguiTarget {
    target: Option<OffscreenTarget>,
    texture: Option<TextureId>,
}

impl EguiTarget {
    /// The target of `size_px`, (re)created and (re)registered with egui when the size changed.
    pub fn ensure(
        &mut self,
        device: &wgpu::Device,
        egui: &Arc<egui::mutex::RwLock<egui_wgpu::Renderer>>,
        size_px: [u32; 2],
        format: wgpu::TextureFormat,
    ) -> Option<&OffscreenTarget> {
        if self.target.as_ref().is_none_or(|t| t.size != size_px) {
            let target = OffscreenTarget::new(device, size_px, format);
            let mut egui = egui.write();
            match self.texture {
                Some(id) => egui.update_egui_texture_from_wgpu_texture(
                    device,
                    &target.view,
                    wgpu::FilterMode::Nearest,
                    id,
                ),
                None => {
                    self.texture = Some(egui.register_native_texture(
                        device,
                        &target.view,
                        wgpu::FilterMode::Nearest,
                    ))
                }
            }
            self.target = Some(target);
        }
        self.target.as_ref()
    }

    /// The current target, if a frame has been drawn.
    pub fn target(&self) -> Option<&OffscreenTarget> {
        self.target.as_ref()
    }

    /// The egui texture showing the target, once registered.
    pub fn texture(&self) -> Option<TextureId> {
        self.texture
    }
}
