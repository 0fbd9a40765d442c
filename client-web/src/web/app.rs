//! The viewer app of the page (an eframe `App`): each frame it pumps the stream, mirrors the
//! session's cut into the painter's node store, moves the camera (mouse, or the scripted
//! `?path=`), reports it as a View when it changed or the last answer was not final, draws
//! the view and the panels, and keeps the page's report current: the status line,
//! `window.casStats()`, a `STEP:` line per scripted frame and a `RESULT:` line whenever the
//! view settles.

use std::rc::Rc;
use std::time::Duration;

use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::render::RenderSettings;
use cas_client::render::orbit::{OrbitCamera, UpAxis};
use cas_client::ui::input;
use cas_client::ui::settings::StreamingSettings;
use cas_protocol::msg::{Camera, ViewMode};
use egui::Color32;
use glam::Vec3;

use super::dom;
use super::dp_painter::DpPainter;
use super::net::Net;
use super::painter::ViewPainter;
use super::panels;
use crate::params::{PageMode, PageParams};
use crate::report::{PageReport, VIEW_BACKGROUND_RGB};
use cas_client::live::Status;
use cas_client::render::sync::sync_store;
use cas_client::ui::frame_clock::FrameClock;
use cas_client::ui::view_area::ViewArea;

pub struct WebApp {
    pub params: PageParams,
    pub net: Rc<Net>,
    pub painter: ViewPainter,
    /// Draws the cut of a differential-point model (made when one opens).
    pub dp: Option<DpPainter>,
    pub settings: RenderSettings,
    /// On-demand mode and byte budget (from `?mode=` and `?budget_kib=`, then the panel).
    pub streaming: StreamingSettings,
    /// The sun control (a `?sun=` light stays until it is used).
    pub shadows: cas_client::ui::shadows::ShadowControls,
    /// The refinement window last dragged with ctrl, view pixels `[x, y, w, h]`.
    window_px: Option<[u32; 4]>,
    drag_start: Option<egui::Pos2>,
    pub orbit: OrbitCamera,
    model_frame: Option<ModelFrame>,
    pub path_frame: u32,
    last_sent: Option<(Camera, [u32; 2])>,
    viewport_px: [u32; 2],
    cut_revision: u64,
    pub first_image_ms: Option<f64>,
    pub converged_ms: Option<f64>,
    was_settled: bool,
    pub report: PageReport,
    pub store_errors: usize,
    pub clock: FrameClock,
    /// Bytes received per second, over the last second or so.
    pub bytes_per_s: f64,
    rate_mark: (f64, u64),
    app_ready_ms: f64,
    first_frame_ms: Option<f64>,
    status_shown: String,
    /// The token prompt was shown (once per page load).
    token_asked: bool,
}

impl WebApp {
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        params: PageParams,
        url: String,
        token: Option<String>,
    ) -> Self {
        let painter = ViewPainter::new(cc, params.generation, params.msaa);
        let mut settings = RenderSettings::default();
        if !painter.is_gpu() {
            settings.generation = cas_client::render::Generation::Cpu;
        }
        let streaming = StreamingSettings {
            on_demand: params.mode == PageMode::Demand,
            budget_on: params.budget_kib.is_some(),
            budget_kib: params.budget_kib.unwrap_or(64),
        };
        let net = Net::new(&url, params.model.clone(), cc.egui_ctx.clone());
        net.stream_mut().set_light(params.light);
        net.stream_mut().set_token(token);
        WebApp {
            net,
            params,
            painter,
            dp: None,
            settings,
            streaming,
            shadows: cas_client::ui::shadows::ShadowControls::default(),
            window_px: None,
            drag_start: None,
            orbit: OrbitCamera::fit(Vec3::splat(-1.0), Vec3::splat(1.0), UpAxis::Y),
            model_frame: None,
            path_frame: 0,
            last_sent: None,
            viewport_px: [1, 1],
            cut_revision: 0,
            first_image_ms: None,
            converged_ms: None,
            was_settled: false,
            report: PageReport::default(),
            store_errors: 0,
            clock: FrameClock::default(),
            bytes_per_s: 0.0,
            rate_mark: (dom::now_ms(), 0),
            app_ready_ms: dom::now_ms(),
            first_frame_ms: None,
            status_shown: String::new(),
            token_asked: false,
        }
    }

    fn path(&self) -> Option<CameraPath> {
        self.params.path
    }

    pub fn path_done(&self) -> bool {
        self.path().is_none_or(|p| self.path_frame + 1 >= p.frames)
    }

    /// The View of the current camera and viewport has been answered with nothing left to do.
    fn view_settled(&self) -> bool {
        self.net.stream().settled() && self.last_sent == Some((self.camera(), self.viewport_px))
    }

    fn camera(&self) -> Camera {
        match (self.path(), self.model_frame) {
            (Some(path), Some(frame)) => path.camera(self.path_frame, &frame),
            _ => self.orbit.camera(),
        }
    }

    /// Makes the painter's store hold exactly the session's cut (new nodes decoded once).
    fn sync_store(&mut self) {
        let stream = self.net.stream();
        let Some(session) = stream.session() else {
            self.painter.store().clear();
            if let Some(dp) = self.dp.as_mut() {
                let _ = dp.set_dps(&[], None);
            }
            self.cut_revision += 1;
            return;
        };
        if session.is_differential() {
            let (dps, colors) = session.cut_dp_arrays();
            let painter = self
                .dp
                .get_or_insert_with(|| DpPainter::new(self.painter.dp_gpu()));
            if painter.set_dps(&dps, colors.as_deref()).is_err() {
                self.store_errors += 1;
            }
            self.cut_revision += 1;
            return;
        }
        let synced = sync_store(self.painter.store(), session);
        if let Some((id, why)) = synced.failed.first() {
            self.store_errors += synced.failed.len();
            dom::console_warn(&format!(
                "{} nodes not drawn (first {id:?}: {why})",
                synced.failed.len()
            ));
        }
        self.cut_revision += 1;
    }

    /// Fits the camera to the open model again, keeping its up axis.
    /// Asks for the shadow control's light, and shades from it (a light fixed to the model).
    pub fn apply_light(&mut self) {
        let (light, direction) = self.shadows.light(self.orbit.up);
        self.net.stream_mut().set_light(light);
        self.settings.shading.light_dir_model = direction;
    }

    pub fn refit(&mut self) {
        if let Some(info) = self.net.stream().session().map(|s| s.info().clone()) {
            self.orbit = OrbitCamera::fit_model(&info, self.orbit.up);
        }
    }

    /// A setting the next View carries changed: send it even if the camera did not move.
    pub fn resend_view(&mut self) {
        self.last_sent = None;
    }

    fn on_model_opened(&mut self, info: &cas_protocol::msg::ModelInfo) {
        let up = match self.params.z_up {
            Some(true) => UpAxis::Z,
            Some(false) => UpAxis::Y,
            None => UpAxis::for_model(info),
        };
        self.orbit = OrbitCamera::fit_model(info, up);
        self.model_frame = Some(ModelFrame::of(info));
        self.settings.shading.light_dir_model = self
            .params
            .light
            .map(|l| cas_client::render::shading::model_light_direction(&l.source, info));
        if info.codec.kind != cas_protocol::quant::ModelKind::Differential {
            self.dp = None;
        }
        self.path_frame = 0;
        self.last_sent = None;
    }

    /// Sends a View when the camera changed or the last answer left work to do; advances
    /// the scripted path once the current frame has settled.
    fn drive_views(&mut self, now_ms: f64, viewport_px: [u32; 2]) {
        if self.net.stream().status() != &Status::Streaming || self.model_frame.is_none() {
            return;
        }
        self.viewport_px = viewport_px;
        if let Some(path) = self.path()
            && self.view_settled()
            && self.path_frame + 1 < path.frames
        {
            self.refresh_report("step");
            dom::console_log(&self.report.line("STEP"));
            self.path_frame += 1;
        }
        let camera = self.camera();
        let changed = self.last_sent != Some((camera, viewport_px));
        if self.net.stream().view_due(changed, now_ms) {
            let [w, h] = viewport_px;
            let mode = if self.streaming.on_demand {
                // Without a dragged window: the centre half of the view.
                let window =
                    self.window_px
                        .unwrap_or([w / 4, h / 4, (w / 2).max(1), (h / 2).max(1)]);
                ViewMode::OnDemand { window_px: window }
            } else {
                ViewMode::ViewDependent
            };
            let budget = self.streaming.budget_bytes();
            let sent = self
                .net
                .stream_mut()
                .send_view(now_ms, &camera, viewport_px, mode, budget);
            if sent.is_some() {
                self.last_sent = Some((camera, viewport_px));
            }
        }
    }

    pub fn refresh_report(&mut self, event: &str) {
        let converged = self.view_settled() && self.path_done();
        let path_frames = self.path().map_or(0, |p| p.frames);
        let camera = self.model_frame.map(|_| self.camera());
        let s = self.net.stream();
        let r = &mut self.report;
        r.event = event.to_owned();
        r.backend = self.painter.backend.label().to_owned();
        r.generation = match &self.dp {
            Some(dp) if dp.is_gpu() => "gpu".to_owned(),
            Some(_) => "cpu".to_owned(),
            None => self.painter.generation(&self.settings).to_owned(),
        };
        r.adapter = self.painter.adapter.clone();
        r.status = s.status().label();
        r.model = s
            .session()
            .map(|x| x.info().name.clone())
            .unwrap_or_default();
        r.nodes_in_cut = s.session().map_or(0, |x| x.cut_len());
        match &self.dp {
            Some(dp) => {
                r.frames_drawn = dp.frames_drawn;
                r.points_drawn = dp.drawn;
            }
            None => {
                r.frames_drawn = self.painter.frames_drawn;
                r.points_drawn = self.painter.points_drawn;
            }
        }
        r.bytes_received = s.bytes_in();
        r.bytes_sent = s.bytes_out();
        r.connection_bytes_received = s.connection_bytes_in();
        r.updates = s.totals.updates;
        r.payload_bytes = s.totals.payload_bytes;
        r.connections = s.totals.connections;
        r.resumes = s.totals.resumes;
        r.resent_payload_bytes = s.totals.resent_payload_bytes;
        r.shadow_values = s.totals.shadow_values;
        r.shadows_complete = s
            .session()
            .is_some_and(cas_client::session::ClientSession::shadows_complete);
        r.converged = converged;
        r.path_frame = self.path_frame;
        r.path_frames = path_frames;
        r.first_image_ms = self.first_image_ms;
        r.converged_ms = self.converged_ms;
        r.camera = camera;
        r.ui_frames = self.clock.frames;
        r.frame_ms = self.clock.frame_ms;
        r.app_ready_ms = Some(self.app_ready_ms);
        r.first_update_ms = s.first_update_ms;
        r.first_frame_ms = self.first_frame_ms;
        r.error = s.last_error.clone();
    }

    fn view_panel(&mut self, ui: &mut egui::Ui, now_ms: f64) {
        let area = ViewArea::allocate(ui);
        let viewport_px = area.viewport_px;
        if self.path().is_none() {
            // The desktop viewer's controls: orbit, pan, zoom, WASD fly, F fit, ctrl-drag window.
            let input = input::apply(ui, &area.response, &mut self.orbit, &mut self.drag_start);
            if self.shadows.drag(input.light_drag_px) {
                self.apply_light();
            }
            if input.fit_requested {
                self.refit();
            }
            if let Some(w) = input.window_px {
                self.window_px = Some(area.window_px(w));
                self.streaming.on_demand = true;
                self.last_sent = None;
            }
        }
        self.drive_views(now_ms, viewport_px);
        let camera = self.camera();
        // Nothing to draw before the first nodes: skip the (software) clear of the frame.
        let drawn_nodes = match &self.dp {
            Some(dp) => dp.len(),
            None => self.painter.node_count(),
        };
        let texture = if let Some(dp) = self.dp.as_mut().filter(|d| d.len() > 0) {
            dp.draw(ui.ctx(), &camera, viewport_px, self.cut_revision)
        } else if self.dp.is_none() && self.painter.node_count() > 0 {
            self.painter.draw(
                ui.ctx(),
                &camera,
                viewport_px,
                &self.settings,
                self.cut_revision,
            )
        } else {
            None
        };
        if texture.is_some() && self.first_image_ms.is_none() && drawn_nodes > 0 {
            self.first_image_ms = Some(now_ms);
        }
        let [r, g, b] = VIEW_BACKGROUND_RGB;
        area.show(ui, texture, Color32::from_rgb(r, g, b), self.drag_start);
        let rect = area.rect;
        self.report.viewport_px = viewport_px;
        self.report.view_rect_css = [rect.min.x, rect.min.y, rect.width(), rect.height()];
    }

    /// A server that refused the page's token (or its lack of one) gets one prompt.
    fn ask_token_if_refused(&mut self) {
        let refused = self.net.stream().refused();
        if refused == Some(cas_protocol::msg::ErrorCode::Unauthorized) && !self.token_asked {
            self.token_asked = true;
            let why = match self.net.stream().status() {
                Status::Failed(why) => why.clone(),
                _ => String::new(),
            };
            dom::ask_token_and_reload(&why);
        }
    }

    /// Status line, stats JSON and the RESULT line when the view has just settled.
    fn publish(&mut self, now_ms: f64) {
        let settled = self.view_settled() && self.path_done();
        if settled && !self.was_settled {
            self.converged_ms.get_or_insert(now_ms);
            self.refresh_report("converged");
            dom::console_log(&self.report.line("RESULT"));
        } else {
            self.refresh_report(if settled { "converged" } else { "update" });
        }
        self.was_settled = settled;
        dom::set_stats_json(self.report.json());
        let label = self.net.stream().status().label();
        if label != self.status_shown {
            let text = format!("{} · {}", self.painter.backend.label(), label);
            dom::set_status(&label, &text);
            self.status_shown = label;
        }
    }
}

impl eframe::App for WebApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now_ms = dom::now_ms();
        self.clock.tick(now_ms);
        let (mark_ms, mark_bytes) = self.rate_mark;
        if now_ms - mark_ms >= 1000.0 {
            let bytes = self.net.stream().bytes_in();
            self.bytes_per_s = bytes.saturating_sub(mark_bytes) as f64 * 1e3 / (now_ms - mark_ms);
            self.rate_mark = (now_ms, bytes);
        }
        self.net.pump();
        let opened = self.net.stream_mut().take_opened();
        if let Some(info) = opened {
            self.on_model_opened(&info);
        }
        if self.first_frame_ms.is_none() {
            self.first_frame_ms = Some(now_ms);
        }
        let cut_changed = self.net.stream_mut().take_cut_changed();
        if cut_changed {
            self.sync_store();
        }
        panels::top_bar(self, ui);
        panels::side_panel(self, ui);
        egui::CentralPanel::no_frame().show(ui, |ui| self.view_panel(ui, now_ms));
        self.publish(now_ms);
        self.ask_token_if_refused();
        let ctx = ui.ctx();
        // Socket events repaint by themselves; time-driven work needs a timer.
        let settled = self.view_settled();
        let wake_at_ms = self.net.stream().wake_at_ms();
        if !settled || !self.path_done() || self.painter.awaiting_counters {
            ctx.request_repaint_after(Duration::from_millis(30));
        }
        if let Some(at) = wake_at_ms {
            ctx.request_repaint_after(Duration::from_secs_f64(((at - now_ms) / 1e3).max(0.0)));
        }
    }
}
