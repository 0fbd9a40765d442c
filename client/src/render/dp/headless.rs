//! The DP renderer on a windowless device (lavapipe included) drawing into an offscreen
//! target, timed and read back: what tests and benchmarks use.

use std::time::Instant;

use cas_protocol::msg::Camera;

use super::gpu::DpRenderer;
use super::{DpFrameStats, DpRenderSettings};
use crate::render::RenderError;
use crate::render::headless::{GpuContext, OFFSCREEN_FORMAT};
use crate::render::image::RenderedImage;
use crate::render::target::OffscreenTarget;

/// A device, a [`DpRenderer`] and the offscreen target of the last requested size.
pub struct DpHeadless {
    pub context: GpuContext,
    pub renderer: DpRenderer,
    target: Option<OffscreenTarget>,
}

impl DpHeadless {
    /// Opens the default adapter; `msaa` `None` takes the best the adapter offers (4 or 1).
    /// Use 1 for [`super::DpOutput::Ids`] and [`super::DpOutput::Normals`].
    pub fn new(msaa: Option<u32>) -> Result<Self, RenderError> {
        let context = GpuContext::new_headless()?;
        let msaa = msaa.unwrap_or_else(|| context.best_msaa());
        let renderer = DpRenderer::new(&context.device, &context.queue, OFFSCREEN_FORMAT, msaa)?;
        Ok(DpHeadless {
            context,
            renderer,
            target: None,
        })
    }

    /// Renders one frame and waits for the GPU; `frame_ms` covers encode, submit and
    /// completion, not the read-back.
    pub fn render(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &DpRenderSettings,
    ) -> Result<DpFrameStats, RenderError> {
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
        let start = Instant::now();
        let mut encoder = self
            .context
            .device
            .create_command_encoder(&Default::default());
        let mut stats = self
            .renderer
            .render(&mut encoder, camera, size, settings, &target.view);
        self.context.queue.submit([encoder.finish()]);
        self.context
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        stats.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(stats)
    }

    /// [`Self::render`], then the image read back.
    pub fn render_image(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        settings: &DpRenderSettings,
    ) -> Result<(RenderedImage, DpFrameStats), RenderError> {
        let stats = self.render(camera, viewport_px, settings)?;
        let Some(target) = &self.target else {
            return Err(RenderError::Gpu("no target".into()));
        };
        let image = target.read(&self.context.device, &self.context.queue)?;
        Ok((image, stats))
    }
}
