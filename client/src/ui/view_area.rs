//! The view's area in a front end's central panel: its rectangle and pointer response, its
//! size in physical pixels (what Views and renderers take), the ctrl-drag window scaled to
//! them, and the frame's image (or the background before there is one) with the drag
//! rectangle over it.

use egui::{Color32, Rect, Response, Sense, TextureId, Ui};

/// See the module docs.
pub struct ViewArea {
    pub rect: Rect,
    pub response: Response,
    /// Physical pixels per egui point.
    pub pixels_per_point: f32,
    pub viewport_px: [u32; 2],
}

impl ViewArea {
    /// Takes all the space left in `ui`.
    pub fn allocate(ui: &mut Ui) -> Self {
        let size = ui.available_size();
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        let pixels_per_point = ui.ctx().pixels_per_point();
        let px = |points: f32| (points * pixels_per_point).round().max(1.0) as u32;
        ViewArea {
            rect,
            response,
            pixels_per_point,
            viewport_px: [px(rect.width()), px(rect.height())],
        }
    }

    /// A window `[x, y, w, h]` in egui points (the input's ctrl-drag) in physical pixels.
    pub fn window_px(&self, window_points: [u32; 4]) -> [u32; 4] {
        window_points.map(|v| (v as f32 * self.pixels_per_point) as u32)
    }

    /// Draws the frame's image over the whole area, or `background` without one, and the
    /// window being dragged from `drag_start`.
    pub fn show(
        &self,
        ui: &Ui,
        image: Option<TextureId>,
        background: Color32,
        drag_start: Option<egui::Pos2>,
    ) {
        let painter = ui.painter();
        painter.rect_filled(self.rect, 0.0, background);
        if let Some(id) = image {
            let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            painter.image(id, self.rect, uv, Color32::WHITE);
        }
        if let (Some(start), Some(now)) = (drag_start, self.response.interact_pointer_pos()) {
            let r = Rect::from_two_pos(start, now);
            painter.rect_stroke(r, 0.0, (1.0, Color32::YELLOW), egui::StrokeKind::Inside);
        }
    }
}
