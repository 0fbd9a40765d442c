//! The desktop viewer (eframe with its wgpu renderer): a connect bar, a settings and stats
//! panel, and the view — the [`Renderer`] draws into an offscreen texture that egui shows, so
//! the renderer needs nothing from egui but a device. Views are sent when the camera moves,
//! at most [`VIEWS_PER_SECOND`] a second; every Update is applied to the session and mirrored
//! into the renderer's node store. Errors (bad server data, a lost connection) are shown and
//! the last cut stays on screen, so the app stays usable.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use cas_protocol::msg::{ModelSummary, ViewMode};
use egui::{Color32, Rect, Sense, TextureId};
use glam::Vec3;

use super::input::{self, ViewInput};
use super::panels;
use super::stream::{StreamClient, StreamError, sync_store};
use crate::egui_target::EguiTarget;
use crate::render::orbit::{OrbitCamera, UpAxis};
use crate::render::{FrameStats, RenderSettings, Renderer};

pub const VIEWS_PER_SECOND: f64 = 10.0;
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Start-up options (the `view` subcommand).
#[derive(Clone, Debug, Default)]
pub struct ViewerOptions {
    pub server: Option<String>,
    pub model: Option<String>,
    /// Close the window after this many seconds (scripted runs).
    pub exit_after_s: Option<f64>,
    /// Save the view as PNG just before closing.
    pub screenshot_on_exit: Option<PathBuf>,
}

struct GpuView {
    device: wgpu::Device,
    queue: wgpu::Queue,
    egui: std::sync::Arc<egui::mutex::RwLock<eframe::egui_wgpu::Renderer>>,
    renderer: Renderer,
    image: EguiTarget,
}

/// Numbers the stats panel shows.
#[derive(Clone, Debug, Default)]
pub struct LiveStats {
    pub frame_ms: f64,
    pub frame: FrameStats,
    pub bytes_per_s: f64,
    bytes_window: Vec<(Instant, u64)>,
}

pub struct Viewer {
    pub options: ViewerOptions,
    pub address: String,
    pub models: Vec<ModelSummary>,
    pub model: String,
    pub client: Option<StreamClient>,
    gpu: Option<GpuView>,
    pub orbit: OrbitCamera,
    pub settings: RenderSettings,
    pub on_demand: bool,
    pub window_px: Option<[u32; 4]>,
    pub budget_on: bool,
    pub budget_kib: u32,
    pub msaa_note: String,
    pub error: Option<String>,
    pub status: String,
    pub stats: LiveStats,
    pub(crate) camera_dirty: bool,
    last_view: Instant,
    last_frame: Instant,
    drag_start: Option<egui::Pos2>,
    started: Instant,
    pub screenshot_requested: bool,
    screenshots: u32,
}

impl Viewer {
    pub fn new(cc: &eframe::CreationContext<'_>, options: ViewerOptions) -> Self {
        let mut error = None;
        let gpu = cc.wgpu_render_state.as_ref().and_then(|rs| {
            let f = rs.adapter.get_texture_format_features(FORMAT);
            let msaa = if f.flags.sample_count_supported(4) {
                4
            } else {
                1
            };
            match Renderer::new(&rs.device, &rs.queue, FORMAT, msaa) {
                Ok(renderer) => Some(GpuView {
                    device: rs.device.clone(),
                    queue: rs.queue.clone(),
                    egui: rs.renderer.clone(),
                    renderer,
                    image: EguiTarget::default(),
                }),
                Err(e) => {
                    error = Some(format!("renderer: {e}"));
                    None
                }
            }
        });
        let msaa_note = gpu
            .as_ref()
            .map_or("no GPU".into(), |g| format!("MSAA {}x", g.renderer.msaa()));
        let mut v = Viewer {
            address: options
                .server
                .clone()
                .unwrap_or_else(|| "tcp://127.0.0.1:7878".into()),
            model: options.model.clone().unwrap_or_default(),
            options,
            models: Vec::new(),
            client: None,
            gpu,
            orbit: OrbitCamera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), UpAxis::Y),
            settings: RenderSettings::default(),
            on_demand: false,
            window_px: None,
            budget_on: false,
            budget_kib: 64,
            msaa_note,
            error,
            status: "not connected".into(),
            stats: LiveStats::default(),
            camera_dirty: false,
            last_view: Instant::now(),
            last_frame: Instant::now(),
            drag_start: None,
            started: Instant::now(),
            screenshot_requested: false,
            screenshots: 0,
        };
        if v.options.server.is_some() {
            v.connect();
            if !v.model.is_empty() {
                let m = v.model.clone();
                v.open(&m);
            }
        }
        v
    }

    pub fn connect(&mut self) {
        self.client = None;
        match StreamClient::connect(&self.address, "cas-desktop") {
            Ok(c) => {
                self.status = format!("connected to {} ({} models)", c.server_name, c.models.len());
                self.models = c.models.clone();
                if self.model.is_empty()
                    && let Some(m) = self.models.first()
                {
                    self.model = m.name.clone();
                }
                self.client = Some(c);
                self.error = None;
            }
            Err(e) => self.error = Some(format!("connect: {e}")),
        }
    }

    pub fn open(&mut self, name: &str) {
        let Some(client) = self.client.as_mut() else {
            return;
        };
        match client.open(name) {
            Ok(info) => {
                let q = &info.codec.quant;
                let (lo, hi) = (Vec3::from(q.bbox_min), Vec3::from(q.bbox_max));
                self.orbit = OrbitCamera::fit(lo, hi, UpAxis::guess(lo, hi));
                self.status = format!(
                    "{}: {} nodes, {} input points",
                    info.name, info.nodes, info.input_points
                );
                self.camera_dirty = true;
                self.error = None;
                if let Some(g) = self.gpu.as_mut() {
                    g.renderer.nodes().clear();
                }
                self.sync_nodes();
            }
            Err(e) => self.fail(e),
        }
    }

    pub fn fit(&mut self) {
        if let Some(info) = self.client.as_ref().and_then(StreamClient::info) {
            let q = &info.codec.quant;
            let (lo, hi) = (Vec3::from(q.bbox_min), Vec3::from(q.bbox_max));
            self.orbit = OrbitCamera::fit(lo, hi, self.orbit.up);
            self.camera_dirty = true;
        }
    }

    /// Shows the error; a broken stream is dropped (its last cut stays drawn).
    fn fail(&mut self, e: StreamError) {
        self.error = Some(e.to_string());
        self.status = "disconnected after an error; the last cut stays on screen".into();
        self.client = None;
    }

    fn sync_nodes(&mut self) {
        let (Some(client), Some(g)) = (self.client.as_ref(), self.gpu.as_mut()) else {
            return;
        };
        if let Some(session) = client.session() {
            let r = sync_store(g.renderer.nodes(), session);
            if let Some((id, why)) = r.failed.first() {
                self.error = Some(format!(
                    "{} nodes not drawn (first {id:?}: {why})",
                    r.failed.len()
                ));
            }
        }
    }

    fn pump_stream(&mut self, viewport_px: [u32; 2]) {
        let Some(client) = self.client.as_mut() else {
            return;
        };
        match client.poll(None) {
            Ok(0) => {}
            Ok(_) => self.sync_nodes(),
            Err(e) => return self.fail(e),
        }
        let Some(client) = self.client.as_mut() else {
            return;
        };
        let due = self.last_view.elapsed().as_secs_f64() >= 1.0 / VIEWS_PER_SECOND;
        if client.session().is_some() && self.camera_dirty && due && client.views_in_flight() < 2 {
            let mode = match (self.on_demand, self.window_px) {
                (true, Some(w)) => ViewMode::OnDemand { window_px: w },
                _ => ViewMode::ViewDependent,
            };
            let budget = self.budget_on.then(|| self.budget_kib.saturating_mul(1024));
            if let Err(e) = client.send_view(&self.orbit.camera(), viewport_px, mode, budget) {
                return self.fail(e);
            }
            self.camera_dirty = false;
            self.last_view = Instant::now();
        }
        let now = Instant::now();
        let w = &mut self.stats.bytes_window;
        w.push((now, client.link().bytes_in()));
        w.retain(|(t, _)| now.duration_since(*t) < Duration::from_secs(2));
        if let (Some(a), Some(b)) = (w.first(), w.last()) {
            let dt = b.0.duration_since(a.0).as_secs_f64();
            self.stats.bytes_per_s = if dt > 0.0 {
                (b.1 - a.1) as f64 / dt
            } else {
                0.0
            };
        }
    }

    /// Renders into the offscreen texture and returns its egui id.
    fn draw(&mut self, viewport_px: [u32; 2]) -> Option<TextureId> {
        let g = self.gpu.as_mut()?;
        let target = g.image.ensure(&g.device, &g.egui, viewport_px, FORMAT)?;
        let mut encoder = g.device.create_command_encoder(&Default::default());
        g.renderer.render(
            &mut encoder,
            &self.orbit.camera(),
            viewport_px,
            &self.settings,
            &target.view,
        );
        g.queue.submit([encoder.finish()]);
        g.renderer.after_submit();
        match g.renderer.poll_stats(false) {
            Ok(Some(s)) => self.stats.frame = s,
            Ok(None) => {}
            Err(e) => self.error = Some(e.to_string()),
        }
        if self.settings.sampling == crate::render::Sampling::Pseudo {
            self.settings.seed = self.settings.seed.wrapping_add(1);
        }
        g.image.texture()
    }

    /// Saves the current view next to the working directory (or to `path`).
    pub fn save_screenshot(&mut self, path: Option<PathBuf>) {
        let Some(g) = self.gpu.as_ref() else { return };
        let Some(target) = g.image.target() else {
            return;
        };
        let path = path.unwrap_or_else(|| {
            self.screenshots += 1;
            PathBuf::from(format!("cas-screenshot-{}.png", self.screenshots))
        });
        match target
            .read(&g.device, &g.queue)
            .and_then(|img| img.save_png(&path))
        {
            Ok(()) => self.status = format!("saved {}", path.display()),
            Err(e) => self.error = Some(format!("screenshot: {e}")),
        }
    }

    fn view_panel(&mut self, ui: &mut egui::Ui) {
        let size = ui.available_size();
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let viewport_px = [
            (rect.width() * ppp).max(1.0) as u32,
            (rect.height() * ppp).max(1.0) as u32,
        ];
        let ViewInput {
            camera_moved,
            fit_requested,
            window_px,
        } = input::apply(ui, &response, &mut self.orbit, &mut self.drag_start);
        if fit_requested {
            self.fit();
        }
        if let Some(w) = window_px {
            let s = ppp;
            self.window_px = Some([
                (w[0] as f32 * s) as u32,
                (w[1] as f32 * s) as u32,
                (w[2] as f32 * s) as u32,
                (w[3] as f32 * s) as u32,
            ]);
            self.on_demand = true;
            self.camera_dirty = true;
        }
        self.camera_dirty |= camera_moved;
        self.pump_stream(viewport_px);
        if let Some(id) = self.draw(viewport_px) {
            let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            ui.painter().image(id, rect, uv, Color32::WHITE);
        } else {
            ui.painter().rect_filled(rect, 0.0, Color32::from_gray(20));
        }
        if let (Some(start), Some(now)) = (self.drag_start, response.interact_pointer_pos()) {
            let r = Rect::from_two_pos(start, now);
            ui.painter()
                .rect_stroke(r, 0.0, (1.0, Color32::YELLOW), egui::StrokeKind::Inside);
        }
    }
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        let dt = now.duration_since(self.last_frame).as_secs_f64() * 1e3;
        self.stats.frame_ms = if self.stats.frame_ms == 0.0 {
            dt
        } else {
            0.9 * self.stats.frame_ms + 0.1 * dt
        };
        self.last_frame = now;
        panels::top_bar(self, ui);
        panels::side_panel(self, ui);
        egui::CentralPanel::no_frame().show(ui, |ui| self.view_panel(ui));
        if std::mem::take(&mut self.screenshot_requested) {
            self.save_screenshot(None);
        }
        if let Some(limit) = self.options.exit_after_s
            && self.started.elapsed().as_secs_f64() >= limit
        {
            if let Some(path) = self.options.screenshot_on_exit.take() {
                self.save_screenshot(Some(path));
            }
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}

/// Opens the viewer window (blocks until it is closed).
pub fn run(options: ViewerOptions) -> eframe::Result {
    let native = eframe::NativeOptions {
        renderer: eframe::Renderer::Wgpu,
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("cas viewer"),
        ..Default::default()
    };
    eframe::run_native(
        "cas viewer",
        native,
        Box::new(move |cc| Ok(Box::new(Viewer::new(cc, options)))),
    )
}
