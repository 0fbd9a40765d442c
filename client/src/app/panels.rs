//! The viewer's panels: the connect bar (address, connect / cancel, model list), and the side panel
//! with settings (render mode, generation, sampling, point size, shading and light, MSAA
//! note, budget, view-dependent / on-demand) and live stats (fps, cut, points, bytes).

use egui::{Color32, RichText, Slider};

use super::controller::{Conn, Controller};
use super::viewer::Viewer;
use crate::render::dp::DpPrimitive;
use crate::render::orbit::UpAxis;
use crate::render::{Generation, RenderMode, Sampling};

pub fn top_bar(v: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::top("connect").show(ui, |ui| {
        if connect_bar(&mut v.ctl, ui).screenshot {
            v.screenshot_requested = true;
        }
    });
}

/// What the connect bar asked for beyond the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BarActions {
    pub screenshot: bool,
}

/// The connect dialog: address (Enter connects), connect — or, while connecting, a spinner
/// and cancel — the model list from Welcome, open, screenshot, the status line and, in red,
/// the last error. Drawn from the [`Controller`] alone so tests can run it headless.
pub fn connect_bar(ctl: &mut Controller, ui: &mut egui::Ui) -> BarActions {
    let mut actions = BarActions::default();
    ui.horizontal(|ui| {
        ui.label("server");
        let field = ui.add(
            egui::TextEdit::singleline(&mut ctl.address)
                .hint_text("tcp://host:port or ws://host:port/ws")
                .desired_width(260.0),
        );
        let entered = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if let Conn::Connecting { since, .. } = &ctl.conn {
            ui.spinner();
            ui.label(format!("{:.0} s", since.elapsed().as_secs_f64()));
            if ui.button("cancel").clicked() {
                ctl.cancel();
            }
        } else if ui.button("connect").clicked() || entered {
            ctl.connect();
        }
        let connected = ctl.client().is_some();
        let mut open = None;
        ui.add_enabled_ui(connected, |ui| {
            egui::ComboBox::from_id_salt("model")
                .selected_text(ctl.model.clone())
                .show_ui(ui, |ui| {
                    for m in &ctl.models {
                        let label = format!("{} ({} nodes)", m.name, m.nodes);
                        if ui.selectable_label(ctl.model == m.name, label).clicked() {
                            open = Some(m.name.clone());
                        }
                    }
                });
            if ui.button("open").clicked() && !ctl.model.is_empty() {
                open = Some(ctl.model.clone());
            }
        });
        if let Some(name) = open {
            ctl.open(&name);
        }
        actions.screenshot = ui.button("screenshot").clicked();
        ui.label(&ctl.status);
    });
    if let Some(e) = &ctl.error {
        ui.label(RichText::new(e).color(ERROR_RED));
    }
    actions
}

/// Statistical points: render mode, generation, sampling, sizes.
fn point_settings(v: &mut Viewer, ui: &mut egui::Ui) {
    ui.heading("view");
    egui::ComboBox::from_label("render")
        .selected_text(v.settings.mode.label())
        .show_ui(ui, |ui| {
            for m in RenderMode::ALL {
                ui.selectable_value(&mut v.settings.mode, m, m.label());
            }
        });
    ui.horizontal(|ui| {
        ui.selectable_value(
            &mut v.settings.generation,
            Generation::Gpu,
            "GPU generation",
        );
        ui.selectable_value(
            &mut v.settings.generation,
            Generation::Cpu,
            "CPU generation",
        );
    });
    ui.selectable_value(
        &mut v.settings.generation,
        Generation::VertexPulling,
        "vertex pulling",
    );
    ui.horizontal(|ui| {
        ui.selectable_value(&mut v.settings.sampling, Sampling::Quasi, "quasi");
        ui.selectable_value(&mut v.settings.sampling, Sampling::Pseudo, "pseudo");
    });
    ui.add(Slider::new(&mut v.settings.point_size_px, 0.5..=6.0).text("point px"));
    ui.add(Slider::new(&mut v.settings.splat_scale, 0.5..=3.5).text("splat σ"));
    ui.checkbox(&mut v.settings.backface_cull, "back-face culling");
}

/// Statistical points: the Blinn–Phong terms and the movable light.
fn shading_settings(v: &mut Viewer, ui: &mut egui::Ui) {
    ui.separator();
    ui.heading("shading");
    let s = &mut v.settings.shading;
    ui.checkbox(&mut s.lit, "lit");
    ui.add(Slider::new(&mut s.ambient, 0.0..=1.0).text("ambient"));
    ui.add(Slider::new(&mut s.diffuse, 0.0..=1.0).text("diffuse"));
    ui.add(Slider::new(&mut s.specular, 0.0..=1.0).text("specular"));
    ui.add(Slider::new(&mut s.shininess, 1.0..=128.0).text("shininess"));
    let (mut az, mut el) = (
        s.light_dir_view.x.atan2(s.light_dir_view.z),
        s.light_dir_view.y.asin(),
    );
    let moved = ui
        .add(Slider::new(&mut az, -3.1..=3.1).text("light azimuth"))
        .changed()
        | ui.add(Slider::new(&mut el, -1.5..=1.5).text("light elevation"))
            .changed();
    if moved {
        s.light_dir_view = glam::Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
    }
}

/// Differential-point models: the primitive (§5.1 and the §6.1 splats) and the last frame.
fn dp_section(v: &mut Viewer, ui: &mut egui::Ui) {
    ui.heading("differential points");
    let s = &mut v.dp_settings;
    egui::ComboBox::from_label("primitive")
        .selected_text(s.primitive.label())
        .show_ui(ui, |ui| {
            for p in DpPrimitive::ALL {
                ui.selectable_value(&mut s.primitive, p, p.label());
            }
        });
    ui.checkbox(&mut s.backface_cull, "back-face culling (DPs)");
    let f = v.stats.dp;
    ui.label(format!(
        "{} DPs held, {} uploaded B last frame",
        f.dps, f.uploaded_bytes
    ));
    ui.separator();
}

/// The error line's colour.
pub const ERROR_RED: Color32 = Color32::from_rgb(255, 110, 90);

pub fn side_panel(v: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::left("settings").show(ui, |ui| {
        if v.is_differential() {
            dp_section(v, ui);
        }
        let differential = v.is_differential();
        if !differential {
            point_settings(v, ui);
        }
        ui.horizontal(|ui| {
            ui.label("up axis");
            let before = v.orbit.up;
            ui.selectable_value(&mut v.orbit.up, UpAxis::Y, "y");
            ui.selectable_value(&mut v.orbit.up, UpAxis::Z, "z");
            if v.orbit.up != before {
                v.fit();
            }
        });
        if v.msaa_available {
            let mut on = v.msaa_wanted == 4;
            if ui.checkbox(&mut on, "MSAA 4×").changed() {
                v.msaa_wanted = if on { 4 } else { 1 };
            }
        }
        ui.label(&v.msaa_note);
        if !differential {
            shading_settings(v, ui);
        }
        ui.separator();
        ui.heading("streaming");
        let mut changed = ui
            .checkbox(&mut v.on_demand, "on-demand (ctrl-drag a window)")
            .changed();
        changed |= ui.checkbox(&mut v.budget_on, "byte budget").changed();
        if v.budget_on {
            changed |= ui
                .add(Slider::new(&mut v.budget_kib, 1..=4096).text("KiB / update"))
                .changed();
        }
        if changed {
            // The next View carries the new mode or budget.
            v.ctl.camera_dirty = true;
        }
        ui.separator();
        ui.heading("stats");
        let f = v.stats.frame;
        ui.label(format!(
            "{:.1} fps ({:.1} ms)",
            1e3 / v.stats.frame_ms.max(1e-3),
            v.stats.frame_ms
        ));
        if differential {
            ui.label(format!("DPs drawn {}", v.stats.dp.drawn));
        } else {
            ui.label(format!(
                "nodes drawn {} (visible {})",
                f.nodes,
                f.visible_nodes.unwrap_or(0)
            ));
            ui.label(format!(
                "generated points {}",
                f.generated_points.unwrap_or(0)
            ));
            ui.label(format!(
                "upload {} B/frame",
                f.uploaded_node_bytes + f.uploaded_point_bytes
            ));
        }
        if let Some(c) = v.ctl.client() {
            let s = c.stats;
            ui.label(format!("cut {}", c.session().map_or(0, |s| s.cut_len())));
            ui.label(format!(
                "{:.1} KiB/s, {} KiB total",
                v.ctl.bytes_per_s / 1024.0,
                c.link().bytes_in() / 1024
            ));
            ui.label(format!(
                "updates {} (splits {}, merges {})",
                s.updates, s.splits, s.merges
            ));
            ui.label(format!("update latency {:.1} ms", s.last_latency_s * 1e3));
        }
    });
}
