//! The page's panels: a top bar with the connection and model, and a side panel with the
//! render settings (mode, generation where the GPU path exists, sampling, point size,
//! lighting) and the stats — backend and generation path first, so which one is active is
//! always in view.

use cas_client::render::dp::DpPrimitive;
use cas_client::render::{Generation, RenderMode, Sampling};
use egui::{Color32, RichText, Slider};

use super::app::WebApp;
use crate::stream::Status;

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
        if let Some(dp) = app.dp.as_mut() {
            ui.label(if dp.is_gpu() {
                "differential points: DP renderer (per-pixel eq. 5.3 normals)"
            } else {
                "differential points: software rasteriser (no storage buffers here)"
            });
            ui.separator();
            ui.heading("view");
            let s = &mut dp.settings;
            egui::ComboBox::from_label("primitive")
                .selected_text(s.primitive.label())
                .show_ui(ui, |ui| {
                    for p in DpPrimitive::ALL {
                        ui.selectable_value(&mut s.primitive, p, p.label());
                    }
                });
            ui.checkbox(&mut s.backface_cull, "back-face culling");
        } else {
            let generation = match app.painter.generation(&app.settings) {
                "gpu" => "GPU generation (compute pass)".to_owned(),
                _ => match &app.painter.cpu_reason {
                    Some(why) => format!("CPU generation, software raster ({why})"),
                    None => "CPU generation, uploaded".to_owned(),
                },
            };
            ui.label(generation);
            ui.separator();
            ui.heading("view");
            let s = &mut app.settings;
            egui::ComboBox::from_label("render")
                .selected_text(s.mode.label())
                .show_ui(ui, |ui| {
                    for m in RenderMode::ALL {
                        ui.selectable_value(&mut s.mode, m, m.label());
                    }
                });
            if app.painter.is_gpu() {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut s.generation, Generation::Gpu, "GPU gen");
                    ui.selectable_value(&mut s.generation, Generation::Cpu, "CPU gen");
                });
            }
            ui.horizontal(|ui| {
                ui.selectable_value(&mut s.sampling, Sampling::Quasi, "quasi");
                ui.selectable_value(&mut s.sampling, Sampling::Pseudo, "pseudo");
            });
            ui.add(Slider::new(&mut s.point_size_px, 0.5..=6.0).text("point px"));
            ui.checkbox(&mut s.shading.lit, "lit");
            ui.checkbox(&mut s.backface_cull, "back-face culling");
        }
        ui.separator();
        ui.heading("stats");
        let r = &app.report;
        ui.label(format!("{:.1} ms/frame", app.frame_ms));
        ui.label(format!("cut {} nodes", r.nodes_in_cut));
        let drawn = if app.dp.is_some() { "DPs" } else { "points" };
        ui.label(format!("{drawn} {}", r.points_drawn));
        ui.label(format!("frames drawn {}", r.frames_drawn));
        ui.label(format!(
            "received {:.1} KiB (this link {:.1} KiB)",
            r.bytes_received as f64 / 1024.0,
            r.connection_bytes_received as f64 / 1024.0
        ));
        ui.label(format!("updates {}, resumes {}", r.updates, r.resumes));
        if r.path_frames > 0 {
            ui.label(format!("path frame {}/{}", r.path_frame + 1, r.path_frames));
        }
        if let Some(ms) = r.first_image_ms {
            ui.label(format!("first image {ms:.0} ms"));
        }
        if let Some(ms) = r.converged_ms {
            ui.label(format!("converged {ms:.0} ms"));
        }
        if app.store_errors > 0 {
            ui.label(format!("{} nodes not drawn", app.store_errors));
        }
    });
}
