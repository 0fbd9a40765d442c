//! Reading a frame's results back from the GPU: the draw counters of the last finished frame
//! (growing the point buffer after an overflow) and, for tests, the generated points.

use cas_shaders::types::{GpuPoint, NodeDraw};

use super::buffers::point_bytes;
use super::stats::{self, FrameStats};
use super::{RenderError, Renderer};

impl Renderer {
    /// Starts reading back the frame's GPU counters; call after submitting `render`'s encoder.
    pub fn after_submit(&mut self) {
        self.stats.start_map();
    }

    /// The GPU counters of the last frame that finished: blocking waits for the GPU. Grows
    /// the point buffer when that frame asked for more points than fitted, so the caller may
    /// want to render again (`FrameStats::overflowed`).
    pub fn poll_stats(&mut self, blocking: bool) -> Result<Option<FrameStats>, RenderError> {
        let Some(state) = self.stats.poll(&self.device, blocking)? else {
            return Ok(None);
        };
        let mut s = self.last;
        s.visible_nodes = Some(u64::from(state.visible_nodes));
        if s.generated_points.is_none() {
            s.generated_points = Some(u64::from(state.requested));
        }
        s.drawn_points = Some(u64::from(state.instance_count));
        s.overflowed = u64::from(state.requested) > u64::from(state.instance_count)
            && s.uploaded_point_bytes == 0;
        if s.overflowed {
            self.reserve_points(u64::from(state.requested));
        }
        self.last = s;
        Ok(Some(s))
    }

    /// Reads back the per-slot draw ranges and the generated points of the last frame
    /// (blocking; for tests and inspection).
    pub fn read_generated(&self) -> Result<(Vec<NodeDraw>, Vec<GpuPoint>), RenderError> {
        let slots = self.store.slot_count() as u64;
        let draws: Vec<NodeDraw> = stats::read_buffer(
            &self.device,
            &self.queue,
            &self.nodes.draws,
            slots * std::mem::size_of::<NodeDraw>() as u64,
        )?;
        let total = draws
            .iter()
            .map(|d| u64::from(d.offset) + u64::from(d.count))
            .max()
            .unwrap_or(0);
        let points: Vec<GpuPoint> = stats::read_buffer(
            &self.device,
            &self.queue,
            &self.points.points,
            total.min(self.points.capacity) * point_bytes(),
        )?;
        Ok((draws, points))
    }
}
