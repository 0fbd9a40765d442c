//! The page's panels: a top bar with the connection and model, and a side panel with the
//! render settings (mode, generation where the GPU path exists, sampling, point size,
//! lighting) and the stats — backend and generation path first, so which one is active is
//! always in view.

use cas_client::render::Generation;
use cas_client::ui::settings;
use cas_client::ui::stats::{self, Drawn, StatsView};
use egui::{Color32, RichText};

use super::app::WebApp;
use cas_client::live::Status;

pub fn top_bar(app: &mut WebApp, ui: &mut egui::Ui) {
    egui::Panel::top("connection").show(ui, |ui| {
        ui.horizontal(|ui| {
            ui.strong("cas viewer");
            ui.separator();
            let stream = app.net.stream();
            let status = stream.status();
            let color = match status {
                Status::Streaming => Color32::from_rgb(120, 200, 120),
                Status::Reconnecting { .. } | Status::Failed(_) => Color32::from_rgb(255, 150, 90),
                _ => Color32::from_rgb(200, 200, 120),
            };
            ui.label(RichText::new(status.label()).color(color));
            ui.label(stream.url().to_owned());
            if let Some(s) = stream.session() {
                let i = s.info();
                ui.label(format!(
                    "{}: {} nodes, {} input points",
                    i.name, i.nodes, i.input_points
                ));
            }
        });
        if let Some(e) = &app.net.stream().last_error {
            ui.label(RichText::new(e).color(Color32::from_rgb(255, 110, 90)));
        }
    });
}

pub fn side_panel(app: &mut WebApp, ui: &mut egui::Ui) {
    egui::Panel::left("settings").show(ui, |ui| {
        ui.heading("backend");
        ui.label(format!(
            "{} ({})",
            app.painter.backend.label(),
            app.painter.adapter
        ));
        ui.label(path_line(app));
        ui.separator();
        // From here on the desktop viewer's own widgets.
        let differential = app.dp.is_some();
        if let Some(dp) = app.dp.as_mut() {
            settings::dp_settings(ui, &mut dp.settings);
        } else {
            let paths: &[Generation] = if app.painter.is_gpu() {
                &[Generation::Gpu, Generation::Cpu]
            } else {
                &[]
            };
            settings::point_settings(ui, &mut app.settings, paths);
        }
        if settings::up_axis(ui, &mut app.orbit.up) {
            app.refit();
        }
        if !differential {
            ui.separator();
            settings::shading_settings(ui, &mut app.settings.shading);
            ui.separator();
            let action = cas_client::ui::shadows::shadow_settings(ui, &mut app.shadows);
            if action.light_changed {
                app.apply_light();
            }
            if action.view_from_light {
                app.shadows.view_from_light(&mut app.orbit);
            }
        }
        ui.separator();
        if settings::streaming_settings(ui, &mut app.streaming) {
            app.resend_view();
        }
        ui.separator();
        stats::stats_panel(ui, &stats_view(app));
        if app.store_errors > 0 {
            ui.label(format!("{} nodes not drawn", app.store_errors));
        }
    });
}

/// Which drawing path is active, always in view (the tests read it from the report too).
fn path_line(app: &WebApp) -> String {
    if let Some(dp) = &app.dp {
        return if dp.is_gpu() {
            "differential points: DP renderer (per-pixel eq. 5.3 normals)".to_owned()
        } else {
            "differential points: software rasteriser (no storage buffers here)".to_owned()
        };
    }
    match app.painter.generation(&app.settings) {
        "gpu" => "GPU generation (compute pass)".to_owned(),
        _ => match &app.painter.cpu_reason {
            Some(why) => format!("CPU generation, software raster ({why})"),
            None => "CPU generation, uploaded".to_owned(),
        },
    }
}

fn stats_view(app: &WebApp) -> StatsView {
    let r = &app.report;
    let label = if app.dp.is_some() {
        "DPs drawn"
    } else {
        "points drawn"
    };
    let mut extra = vec![
        format!("frames drawn {}", r.frames_drawn),
        format!("resumes {}", r.resumes),
    ];
    if r.path_frames > 0 {
        extra.push(format!("path frame {}/{}", r.path_frame + 1, r.path_frames));
    }
    if let Some(ms) = r.first_image_ms {
        extra.push(format!("first image {ms:.0} ms"));
    }
    if let Some(ms) = r.converged_ms {
        extra.push(format!("converged {ms:.0} ms"));
    }
    StatsView {
        frame_ms: app.clock.frame_ms,
        drawn: Drawn::Count {
            label,
            count: r.points_drawn,
        },
        cut_len: r.nodes_in_cut,
        bytes_per_s: app.bytes_per_s,
        bytes_total: r.bytes_received,
        updates: r.updates,
        splits: app.net.stream().totals.splits,
        merges: app.net.stream().totals.merges,
        latency_ms: None,
        extra,
    }
}
