//! Mouse and keyboard → camera: left-drag orbits, right- or middle-drag pans, the wheel zooms,
//! W/A/S/D/Q/E fly (shift for faster), F fits the model. In on-demand mode a left-drag with
//! ctrl held draws the refinement window instead, and a left-drag with shift held moves the
//! sun of the shadow control (`ViewInput::light_drag_px`).

use egui::{Key, PointerButton, Response, Ui};

use crate::render::orbit::OrbitCamera;

/// What the pointer did to the view this frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ViewInput {
    pub camera_moved: bool,
    pub fit_requested: bool,
    /// A finished ctrl-drag: the window in view pixels `[x, y, w, h]`.
    pub window_px: Option<[u32; 4]>,
    /// How far a shift-drag moved this frame (the camera stays put).
    pub light_drag_px: egui::Vec2,
}

pub fn apply(
    ui: &Ui,
    response: &Response,
    orbit: &mut OrbitCamera,
    drag_start: &mut Option<egui::Pos2>,
) -> ViewInput {
    let mut out = ViewInput::default();
    let rect = response.rect;
    let ctrl = ui.input(|i| i.modifiers.ctrl);
    if response.drag_started_by(PointerButton::Primary) && ctrl {
        *drag_start = response.interact_pointer_pos();
    }
    if let Some(start) = *drag_start {
        if response.drag_stopped() {
            if let Some(end) = response.interact_pointer_pos() {
                let (a, b) = (start - rect.min, end - rect.min);
                let (x0, y0) = (a.x.min(b.x).max(0.0), a.y.min(b.y).max(0.0));
                let (w, h) = ((a.x - b.x).abs(), (a.y - b.y).abs());
                if w >= 2.0 && h >= 2.0 {
                    out.window_px = Some([x0 as u32, y0 as u32, w as u32, h as u32]);
                }
            }
            *drag_start = None;
        }
        return out;
    }
    let delta = response.drag_delta();
    let shift_held = ui.input(|i| i.modifiers.shift);
    if response.dragged_by(PointerButton::Primary) && shift_held {
        out.light_drag_px = delta;
    } else if response.dragged_by(PointerButton::Primary) && delta != egui::Vec2::ZERO {
        orbit.orbit(-delta.x * 0.008, delta.y * 0.008);
        out.camera_moved = true;
    }
    if (response.dragged_by(PointerButton::Secondary) || response.dragged_by(PointerButton::Middle))
        && delta != egui::Vec2::ZERO
    {
        orbit.pan(delta.x, delta.y, rect.height());
        out.camera_moved = true;
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            orbit.zoom((-scroll * 0.002).exp());
            out.camera_moved = true;
        }
    }
    let (dt, keys, shift, fit) = ui.input(|i| {
        let k = |key| if i.key_down(key) { 1.0f32 } else { 0.0 };
        let keys = [
            k(Key::W) - k(Key::S),
            k(Key::D) - k(Key::A),
            k(Key::E) - k(Key::Q),
        ];
        (
            i.stable_dt.min(0.1),
            keys,
            i.modifiers.shift,
            i.key_pressed(Key::F),
        )
    });
    if keys.iter().any(|&k| k != 0.0) && !ui.ctx().egui_wants_keyboard_input() {
        let speed = orbit.distance * if shift { 2.0 } else { 0.5 } * dt;
        orbit.fly(keys[0] * speed, keys[1] * speed, keys[2] * speed);
        out.camera_moved = true;
    }
    out.fit_requested = fit && !ui.ctx().egui_wants_keyboard_input();
    out
}

#[cfg(test)]
mod tests {
    use egui::{Event, Modifiers, PointerButton, Pos2, RawInput, Rect, Sense, vec2};
    use glam::Vec3;

    use super::*;
    use crate::render::orbit::UpAxis;

    /// Presses the left button at (100, 100), drags to the right and up over a few frames with
    /// `modifiers` held, releases; returns the summed sun drag and the camera afterwards.
    fn drag(modifiers: Modifiers) -> (egui::Vec2, OrbitCamera) {
        let ctx = egui::Context::default();
        let mut orbit = OrbitCamera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), UpAxis::Y);
        let mut drag_start = None;
        let mut sun = egui::Vec2::ZERO;
        let at = |x: f32, y: f32| Pos2::new(x, y);
        let button = |pos, pressed| Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed,
            modifiers,
        };
        let frames = vec![
            vec![
                Event::ModifiersChanged(modifiers),
                Event::PointerMoved(at(100.0, 100.0)),
            ],
            vec![button(at(100.0, 100.0), true)],
            vec![Event::PointerMoved(at(120.0, 95.0))],
            vec![Event::PointerMoved(at(150.0, 90.0))],
            vec![Event::PointerMoved(at(180.0, 80.0))],
            vec![button(at(180.0, 80.0), false)],
        ];
        for events in frames {
            let raw = RawInput {
                screen_rect: Some(Rect::from_min_size(Pos2::ZERO, vec2(400.0, 300.0))),
                events,
                ..RawInput::default()
            };
            let output = ctx.run_ui(raw, |ui| {
                let response = ui.allocate_response(ui.available_size(), Sense::click_and_drag());
                sun += apply(ui, &response, &mut orbit, &mut drag_start).light_drag_px;
            });
            output.drop_without_applying_deltas();
        }
        (sun, orbit)
    }

    #[test]
    fn shift_drag_moves_the_sun_and_a_plain_drag_the_camera() {
        let still = OrbitCamera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), UpAxis::Y);
        let (sun, orbit) = drag(Modifiers::SHIFT);
        assert!(sun.x > 20.0 && sun.y < 0.0, "{sun:?}");
        assert_eq!(orbit, still, "the camera stays put while the sun moves");
        let (sun, orbit) = drag(Modifiers::NONE);
        assert_eq!(sun, egui::Vec2::ZERO);
        assert_ne!(orbit.yaw, still.yaw, "a plain drag orbits");
    }
}
