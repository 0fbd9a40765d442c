//! The viewer's panels: the connect bar (address, connect / cancel, model list), and the side panel
//! with settings (render mode, generation, sampling, point size, shading and light, MSAA
//! note, budget, view-dependent / on-demand) and live stats (fps, cut, points, bytes).

use egui::{Color32, RichText};

use super::controller::{Conn, Controller};
use super::viewer::Viewer;
use crate::render::Generation;
use crate::ui::settings;
use crate::ui::stats::{self, Drawn, StatsView};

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
                .hint_text("tcp://host:port or ws://host:port/ws (tls://, wss://)")
                .desired_width(260.0),
        );
        let token = ui.add(
            egui::TextEdit::singleline(&mut ctl.token)
                .password(true)
                .hint_text("token, if the server needs one")
                .desired_width(150.0),
        );
        let entered = (field.lost_focus() || token.lost_focus())
            && ui.input(|i| i.key_pressed(egui::Key::Enter));
        if let (true, Conn::Live { since, .. }) = (ctl.is_connecting(), &ctl.conn) {
            ui.spinner();
            ui.label(format!("{:.0} s", since.elapsed().as_secs_f64()));
            if ui.button("cancel").clicked() {
                ctl.cancel();
            }
        } else if ui.button("connect").clicked() || entered {
            ctl.connect();
        }
        let connected = ctl.is_connected();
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

/// The error line's colour.
pub const ERROR_RED: Color32 = Color32::from_rgb(255, 110, 90);

pub fn side_panel(v: &mut Viewer, ui: &mut egui::Ui) {
    egui::Panel::left("settings").show(ui, |ui| {
        let differential = v.is_differential();
        if differential {
            settings::dp_settings(ui, &mut v.dp_settings);
        } else {
            let paths = [Generation::Gpu, Generation::Cpu, Generation::VertexPulling];
            settings::point_settings(ui, &mut v.settings, &paths);
        }
        if settings::up_axis(ui, &mut v.orbit.up) {
            v.fit();
        }
        if v.msaa_available {
            let mut on = v.msaa_wanted == 4;
            if ui.checkbox(&mut on, "MSAA 4×").changed() {
                v.msaa_wanted = if on { 4 } else { 1 };
            }
        }
        ui.label(&v.msaa_note);
        if !differential {
            ui.separator();
            settings::shading_settings(ui, &mut v.settings.shading);
            ui.separator();
            let action = crate::ui::shadows::shadow_settings(ui, &mut v.shadows);
            if action.light_changed {
                v.apply_light();
            }
            if action.view_from_light {
                v.shadows.view_from_light(&mut v.orbit);
                v.ctl.camera_dirty = true;
            }
        }
        ui.separator();
        if settings::streaming_settings(ui, &mut v.streaming) {
            // The next View carries the new mode or budget.
            v.ctl.camera_dirty = true;
        }
        ui.separator();
        stats::stats_panel(ui, &stats_view(v, differential));
    });
}

/// The stats panel's numbers from the viewer's last frame and its stream.
fn stats_view(v: &Viewer, differential: bool) -> StatsView {
    let mut view = StatsView {
        frame_ms: v.stats.frame_ms,
        drawn: if differential {
            Drawn::Dps(v.stats.dp)
        } else {
            Drawn::Points(v.stats.frame)
        },
        cut_len: 0,
        bytes_per_s: v.ctl.bytes_per_s,
        bytes_total: 0,
        updates: 0,
        splits: 0,
        merges: 0,
        latency_ms: None,
        extra: Vec::new(),
    };
    if let Some(c) = v.ctl.client() {
        view.cut_len = c.session().map_or(0, |s| s.cut_len());
        view.bytes_total = c.bytes_in();
        view.updates = c.totals.updates;
        view.splits = c.totals.splits;
        view.merges = c.totals.merges;
        view.latency_ms = c.last_latency_ms;
    }
    view
}
