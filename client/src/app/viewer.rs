//! The desktop viewer (eframe with its wgpu renderer): a connect bar, a settings and stats
//! panel, and the view — the [`Renderer`] draws into an offscreen texture that egui shows, so
//! the renderer needs nothing from egui but a device. The connection itself (connecting
//! without blocking the UI, Views at a bounded rate, Updates mirrored into the renderer's node
//! store, errors shown while the last cut stays on screen) is the window-free [`Controller`].

use std::path::PathBuf;
use std::rc::Rc;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use cas_protocol::msg::ViewMode;
use egui::{Color32, TextureId};
use glam::Vec3;

use super::controller::ViewerStream;
use super::controller::{Controller, ViewRequest};
use super::panels;
use crate::egui_target::EguiTarget;
use crate::render::dp::{DpFrameStats, DpRenderSettings, DpRenderer};
use crate::render::orbit::{OrbitCamera, UpAxis};
use crate::render::sync::{sync_dps, sync_store};
use crate::render::{FrameStats, RenderSettings, Renderer};
use crate::ui::frame_clock::FrameClock;
use crate::ui::input::{self, ViewInput};
use crate::ui::settings::StreamingSettings;
use crate::ui::view_area::ViewArea;

pub use super::controller::VIEWS_PER_SECOND;
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Start-up options (the `view` subcommand).
#[derive(Clone, Debug, Default)]
pub struct ViewerOptions {
    /// `tcp://HOST:PORT`, `HOST:PORT` or `ws://HOST:PORT/PATH`.
    pub server: Option<String>,
    pub model: Option<String>,
    /// Close the window after this many seconds (scripted runs).
    pub exit_after_s: Option<f64>,
    /// Save the view as PNG just before closing.
    pub screenshot_on_exit: Option<PathBuf>,
    /// A server being made ready by the front end (a local file built and served in
    /// process): the viewer shows its status and connects once it is ready.
    pub pending: Option<Rc<PendingServer>>,
}

/// A server that is not ready yet: `status` says what it is doing (the viewer's status line
/// shows it), `ready` yields the address and model to open, or why there will be none.
#[derive(Debug)]
pub struct PendingServer {
    pub status: Arc<Mutex<String>>,
    pub ready: mpsc::Receiver<Result<(String, String), String>>,
}

struct GpuView {
    device: wgpu::Device,
    queue: wgpu::Queue,
    egui: std::sync::Arc<egui::mutex::RwLock<eframe::egui_wgpu::Renderer>>,
    renderer: Renderer,
    /// Draws differential-point models (§5.1).
    dp: DpRenderer,
    image: EguiTarget,
}

/// Numbers the stats panel shows.
#[derive(Clone, Debug, Default)]
pub struct LiveStats {
    pub frame_ms: f64,
    pub frame: FrameStats,
    /// The last frame of a differential-point model.
    pub dp: DpFrameStats,
}

pub struct Viewer {
    pub options: ViewerOptions,
    /// The connection, the model list, the status and error lines.
    pub ctl: Controller,
    gpu: Option<GpuView>,
    pub orbit: OrbitCamera,
    pub settings: RenderSettings,
    /// How differential-point models are drawn (primitive, shading).
    pub dp_settings: DpRenderSettings,
    /// The sun the server computes shadows from.
    pub shadows: crate::ui::shadows::ShadowControls,
    /// On-demand mode and byte budget.
    pub streaming: StreamingSettings,
    pub window_px: Option<[u32; 4]>,
    pub msaa_note: String,
    /// Whether the adapter can multisample the view 4×.
    pub msaa_available: bool,
    /// The user's MSAA choice (1 or 4); applied by [`Viewer::apply_msaa`].
    pub msaa_wanted: u32,
    pub stats: LiveStats,
    clock: FrameClock,
    drag_start: Option<egui::Pos2>,
    started: Instant,
    pub screenshot_requested: bool,
    screenshots: u32,
}

impl Viewer {
    pub fn new(cc: &eframe::CreationContext<'_>, options: ViewerOptions) -> Self {
        let mut error = None;
        let msaa_available = cc.wgpu_render_state.as_ref().is_some_and(|rs| {
            let f = rs.adapter.get_texture_format_features(FORMAT);
            f.flags.sample_count_supported(4)
        });
        let gpu = cc.wgpu_render_state.as_ref().and_then(|rs| {
            let msaa = if msaa_available { 4 } else { 1 };
            let renderers = Renderer::new(&rs.device, &rs.queue, FORMAT, msaa).and_then(|r| {
                DpRenderer::new(&rs.device, &rs.queue, FORMAT, msaa).map(|dp| (r, dp))
            });
            match renderers {
                Ok((renderer, dp)) => Some(GpuView {
                    device: rs.device.clone(),
                    queue: rs.queue.clone(),
                    egui: rs.renderer.clone(),
                    renderer,
                    dp,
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
        let mut ctl = Controller::new(
            options
                .server
                .clone()
                .unwrap_or_else(|| "tcp://127.0.0.1:7878".into()),
        );
        ctl.error = error;
        if options.server.is_some() {
            match &options.model {
                Some(m) => ctl.connect_and_open(m),
                None => ctl.connect(),
            }
        }
        Viewer {
            options,
            ctl,
            gpu,
            orbit: OrbitCamera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), UpAxis::Y),
            settings: RenderSettings::default(),
            dp_settings: DpRenderSettings::default(),
            shadows: crate::ui::shadows::ShadowControls::default(),
            streaming: StreamingSettings::default(),
            window_px: None,
            msaa_note,
            msaa_available,
            msaa_wanted: if msaa_available { 4 } else { 1 },
            stats: LiveStats::default(),
            clock: FrameClock::default(),
            drag_start: None,
            started: Instant::now(),
            screenshot_requested: false,
            screenshots: 0,
        }
    }

    pub fn fit(&mut self) {
        self.fit_with(self.orbit.up);
    }

    /// Connects once a pending server is ready; until then shows what it is doing.
    fn poll_pending(&mut self) {
        let Some(pending) = self.options.pending.clone() else {
            return;
        };
        match pending.ready.try_recv() {
            Ok(Ok((address, model))) => {
                self.options.pending = None;
                self.ctl.address = address;
                self.ctl.connect_and_open(&model);
            }
            Ok(Err(e)) => {
                self.options.pending = None;
                self.ctl.error = Some(e);
            }
            Err(mpsc::TryRecvError::Empty) => {
                if let Ok(status) = pending.status.lock() {
                    self.ctl.status.clone_from(&status);
                }
            }
            Err(mpsc::TryRecvError::Disconnected) => {
                self.options.pending = None;
                self.ctl.error = Some("the local server stopped before it was ready".into());
            }
        }
    }

    /// Fits the camera to the open model's bounding box, `up` as given.
    fn fit_with(&mut self, up: UpAxis) {
        if let Some(info) = self.ctl.client().and_then(ViewerStream::info) {
            self.orbit = OrbitCamera::fit_model(info, up);
            self.ctl.camera_dirty = true;
        }
    }

    /// The model's own up axis (its hint, or a guess), for a freshly opened model.
    fn fit_new_model(&mut self) {
        let guess = self
            .ctl
            .client()
            .and_then(ViewerStream::info)
            .map(UpAxis::for_model);
        if let Some(up) = guess {
            self.fit_with(up);
        }
    }

    fn pump_stream(&mut self, viewport_px: [u32; 2]) {
        let view = ViewRequest {
            camera: self.orbit.camera(),
            viewport_px,
            mode: match (self.streaming.on_demand, self.window_px) {
                (true, Some(w)) => ViewMode::OnDemand { window_px: w },
                _ => ViewMode::ViewDependent,
            },
            budget_bytes: self.streaming.budget_bytes(),
        };
        let store = self.gpu.as_mut().map(|g| g.renderer.nodes());
        let pumped = self.ctl.pump(None, store, Some(view));
        if pumped.cut_changed
            && let (Some(g), Some(session)) = (
                self.gpu.as_mut(),
                self.ctl.client().and_then(ViewerStream::session),
            )
            && let Err(e) = sync_dps(g.dp.dps(), session)
        {
            self.ctl.error = Some(format!("differential points: {e}"));
        }
        if pumped.model_opened {
            self.fit_new_model();
        }
    }

    /// Rebuilds both renderers when the MSAA choice changed (the sample count is part of
    /// their pipelines) and refills their stores from the session's cut.
    pub fn apply_msaa(&mut self) {
        let Some(g) = self.gpu.as_mut() else { return };
        if g.renderer.msaa() == self.msaa_wanted {
            return;
        }
        let rebuilt = Renderer::new(&g.device, &g.queue, FORMAT, self.msaa_wanted).and_then(|r| {
            DpRenderer::new(&g.device, &g.queue, FORMAT, self.msaa_wanted).map(|dp| (r, dp))
        });
        match rebuilt {
            Ok((renderer, dp)) => {
                g.renderer = renderer;
                g.dp = dp;
                self.msaa_note = format!("MSAA {}x", self.msaa_wanted);
                if let Some(session) = self.ctl.client().and_then(ViewerStream::session) {
                    sync_store(g.renderer.nodes(), session);
                    if let Err(e) = sync_dps(g.dp.dps(), session) {
                        self.ctl.error = Some(format!("differential points: {e}"));
                    }
                }
            }
            Err(e) => {
                self.ctl.error = Some(format!("renderer: {e}"));
                self.msaa_wanted = g.renderer.msaa();
            }
        }
    }

    /// Whether the open model holds differential points.
    /// Asks for the shadow control's light, and shades from it: shadows are for a light fixed
    /// to the model.
    pub fn apply_light(&mut self) {
        let (light, direction) = self.shadows.light(self.orbit.up);
        self.ctl.set_light(light);
        self.settings.shading.light_dir_model = direction;
    }

    pub fn is_differential(&self) -> bool {
        self.ctl
            .client()
            .and_then(ViewerStream::session)
            .is_some_and(|s| s.is_differential())
    }

    /// Renders into the offscreen texture and returns its egui id.
    fn draw(&mut self, viewport_px: [u32; 2]) -> Option<TextureId> {
        let differential = self.is_differential();
        let g = self.gpu.as_mut()?;
        let target = g.image.ensure(&g.device, &g.egui, viewport_px, FORMAT)?;
        let mut encoder = g.device.create_command_encoder(&Default::default());
        if differential {
            let stats = g.dp.render(
                &mut encoder,
                &self.orbit.camera(),
                viewport_px,
                &self.dp_settings,
                &target.view,
            );
            g.queue.submit([encoder.finish()]);
            self.stats.dp = stats;
            return g.image.texture();
        }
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
            Err(e) => self.ctl.error = Some(e.to_string()),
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
            Ok(()) => self.ctl.status = format!("saved {}", path.display()),
            Err(e) => self.ctl.error = Some(format!("screenshot: {e}")),
        }
    }

    fn view_panel(&mut self, ui: &mut egui::Ui) {
        let area = ViewArea::allocate(ui);
        let ViewInput {
            camera_moved,
            fit_requested,
            window_px,
            light_drag_px,
        } = input::apply(ui, &area.response, &mut self.orbit, &mut self.drag_start);
        if self.shadows.drag(light_drag_px) {
            self.apply_light();
        }
        if fit_requested {
            self.fit();
        }
        if let Some(w) = window_px {
            self.window_px = Some(area.window_px(w));
            self.streaming.on_demand = true;
            self.ctl.camera_dirty = true;
        }
        self.ctl.camera_dirty |= camera_moved;
        self.apply_msaa();
        self.pump_stream(area.viewport_px);
        let image = self.draw(area.viewport_px);
        area.show(ui, image, Color32::from_gray(20), self.drag_start);
    }
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.poll_pending();
        self.clock.tick(self.started.elapsed().as_secs_f64() * 1e3);
        self.stats.frame_ms = self.clock.frame_ms;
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
