//! What the page reports about itself: the `RESULT: {json}` console line a test or benchmark
//! reads (backend, cut size, frames drawn, bytes, timings), the `STEP: {json}` line of each
//! scripted camera frame, and the view's background colour with the coverage measure that
//! screenshots are compared by. Pure data, so the browser test decodes the same types.

use cas_protocol::msg::Camera;
use serde::{Deserialize, Serialize};

/// The colour the view is cleared to behind the points, sRGB bytes. Bluish, so the shaded
/// grey of uncoloured models never matches it.
pub const VIEW_BACKGROUND_RGB: [u8; 3] = [16, 16, 48];

/// A pixel differing from the background by more than this in some channel is covered.
pub const COVERAGE_TOLERANCE: u8 = 12;

/// Pixels of an RGBA8 buffer that are not background.
pub fn covered_pixels(rgba: &[u8], background: [u8; 3]) -> usize {
    rgba.chunks_exact(4)
        .filter(|p| (0..3).any(|c| p[c].abs_diff(background[c]) > COVERAGE_TOLERANCE))
        .count()
}

/// The page's state as one JSON object.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PageReport {
    /// `"converged"` (the view is settled), `"step"` (one scripted frame done).
    pub event: String,
    /// `"WebGPU"`, `"WebGL2"` or `"CPU"`: what draws the view.
    pub backend: String,
    /// Where points are generated: `"gpu"` (compute pass) or `"cpu"`.
    pub generation: String,
    pub adapter: String,
    pub status: String,
    pub model: String,
    pub nodes_in_cut: usize,
    pub frames_drawn: u64,
    pub points_drawn: u64,
    /// Over all connections: payloads plus WebSocket frame headers.
    pub bytes_received: u64,
    pub bytes_sent: u64,
    /// Received on the current connection alone (after a Resume: what the resume cost).
    pub connection_bytes_received: u64,
    pub updates: u64,
    pub payload_bytes: u64,
    pub connections: u32,
    pub resumes: u32,
    /// Node payload received again for nodes held when the link was lost (0 after a Resume).
    pub resent_payload_bytes: u64,
    /// Light visibility values received (`?sun=` / `?light=`), and whether every node of
    /// the cut has its final one.
    pub shadow_values: u64,
    pub shadows_complete: bool,
    pub converged: bool,
    pub path_frame: u32,
    pub path_frames: u32,
    /// Milliseconds since navigation start.
    pub first_image_ms: Option<f64>,
    pub converged_ms: Option<f64>,
    /// egui frames run, and their mean interval (ms, exponential average).
    pub ui_frames: u64,
    pub frame_ms: f64,
    /// Milliseconds since navigation start: the app created (graphics up), its first frame,
    /// the first Update applied.
    pub app_ready_ms: Option<f64>,
    pub first_frame_ms: Option<f64>,
    pub first_update_ms: Option<f64>,
    pub viewport_px: [u32; 2],
    /// The view's rectangle in CSS pixels: x, y, width, height.
    pub view_rect_css: [f32; 4],
    pub camera: Option<Camera>,
    pub error: Option<String>,
}

impl PageReport {
    pub fn json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }

    /// The console line: `RESULT: {json}` or `STEP: {json}`.
    pub fn line(&self, tag: &str) -> String {
        format!("{tag}: {}", self.json())
    }

    /// Parses the JSON after a `TAG: ` prefix.
    pub fn parse_line(line: &str, tag: &str) -> Option<Self> {
        let json = line.strip_prefix(tag)?.strip_prefix(": ")?;
        serde_json::from_str(json).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip() {
        let r = PageReport {
            event: "converged".into(),
            backend: "WebGPU".into(),
            nodes_in_cut: 1234,
            bytes_received: 98765,
            first_image_ms: Some(812.5),
            camera: Some(Camera {
                eye: [0.0, 0.0, 3.0],
                target: [0.0; 3],
                up: [0.0, 1.0, 0.0],
                fov_y_rad: 0.8,
                near: 0.01,
                far: 10.0,
            }),
            ..PageReport::default()
        };
        let line = r.line("RESULT");
        assert!(line.starts_with("RESULT: {"));
        assert_eq!(PageReport::parse_line(&line, "RESULT"), Some(r));
        assert_eq!(PageReport::parse_line(&line, "STEP"), None);
    }

    #[test]
    fn coverage_counts_what_differs_from_the_background() {
        let [r, g, b] = VIEW_BACKGROUND_RGB;
        let near_bg = [r + 5, g, b.saturating_sub(5), 255];
        let grey = [60, 60, 60, 255];
        let rgba: Vec<u8> = [near_bg, grey, [r, g, b, 255], grey].concat();
        assert_eq!(covered_pixels(&rgba, VIEW_BACKGROUND_RGB), 2);
    }
}
