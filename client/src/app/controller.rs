//! The viewer's connection controller, kept apart from egui and the GPU so it can be driven
//! (and tested) without a window: the connect dialog's state (idle → connecting… → connected,
//! with cancel), the model list from Welcome, opening a model, the Views, and mirroring the cut
//! into a node store. The stream itself is the browser's [`LiveStream`] over the viewer's
//! [`Link`]: a lost link is reconnected with back-off and resumed (the cut on screen stays and
//! is not sent again), and the status line says so. A bad address, a refused first connect, a
//! server Error that ends the session or a codec this viewer cannot decode becomes the visible
//! `error` text and ends the stream; the last cut stays in the store, so the app stays usable.
//! Nothing here blocks unless the caller asks to wait.

use std::time::{Duration, Instant};

use cas_protocol::msg::{Camera, ModelSummary, ViewMode};

use super::link::Link;
use crate::connection::Endpoint;
use crate::live::{LinkTransport, LiveStream, Status};
use crate::render::NodeStore;
use crate::render::sync::sync_store;

pub use crate::live::VIEWS_PER_SECOND;

/// The name the viewer gives the server in Hello.
pub const CLIENT_NAME: &str = "cas-desktop";

/// The stream the viewer drives.
pub type ViewerStream = LiveStream<LinkTransport>;

/// Where the connection stands.
#[derive(Default)]
pub enum Conn {
    #[default]
    Idle,
    Live {
        stream: Box<ViewerStream>,
        since: Instant,
    },
}

/// The camera report the viewer would send now.
#[derive(Clone, Copy, Debug)]
pub struct ViewRequest {
    pub camera: Camera,
    pub viewport_px: [u32; 2],
    pub mode: ViewMode,
    pub budget_bytes: Option<u32>,
}

/// What one [`Controller::pump`] changed that the viewer must act on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Pumped {
    /// A model was opened: refit the camera (the store was already cleared and refilled).
    pub model_opened: bool,
    /// Updates were applied (or a model opened): the session's cut may have changed.
    pub cut_changed: bool,
}

pub struct Controller {
    /// The connect dialog's address: `tcp://HOST:PORT`, `HOST:PORT` or `ws://HOST:PORT/PATH`.
    pub address: String,
    /// The connect dialog's access token; empty: the command line's `--token`, if any.
    pub token: String,
    /// From the last Welcome.
    pub models: Vec<ModelSummary>,
    /// The model picked in the list.
    pub model: String,
    pub conn: Conn,
    /// The error line under the connect bar.
    pub error: Option<String>,
    pub status: String,
    /// Set when the camera, mode or budget changed; the next due View carries it.
    pub camera_dirty: bool,
    /// Time zero of the stream's millisecond clock.
    epoch: Instant,
    bytes_window: Vec<(Instant, u64)>,
    pub bytes_per_s: f64,
    /// The light shadows are asked for, on this connection and every later one.
    light: Option<cas_protocol::msg::LightRequest>,
}

impl Controller {
    pub fn new(address: impl Into<String>) -> Self {
        Controller {
            address: address.into(),
            token: String::new(),
            models: Vec::new(),
            model: String::new(),
            conn: Conn::Idle,
            error: None,
            status: "not connected".into(),
            camera_dirty: false,
            epoch: Instant::now(),
            bytes_window: Vec::new(),
            bytes_per_s: 0.0,
            light: None,
        }
    }

    /// Shadows from `light` (`None`: off), now and after any reconnect.
    pub fn set_light(&mut self, light: Option<cas_protocol::msg::LightRequest>) {
        self.light = light;
        if let Conn::Live { stream, .. } = &mut self.conn {
            stream.set_light(light);
        }
    }

    pub fn client(&self) -> Option<&ViewerStream> {
        match &self.conn {
            Conn::Live { stream, .. } => Some(stream),
            Conn::Idle => None,
        }
    }

    /// Connecting or greeting: the server has not answered Hello yet.
    pub fn is_connecting(&self) -> bool {
        self.client()
            .is_some_and(|s| matches!(s.status(), Status::Connecting | Status::Handshake))
    }

    /// Greeted: the model list is the server's.
    pub fn is_connected(&self) -> bool {
        self.client().is_some_and(|s| {
            !matches!(
                s.status(),
                Status::Connecting | Status::Handshake | Status::Failed(_)
            )
        })
    }

    fn now_ms(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64() * 1e3
    }

    /// Starts connecting to `address` (dropping any current connection) and returns at once.
    pub fn connect(&mut self) {
        self.start(None);
    }

    /// [`Controller::connect`], then opens `model` once the server has answered.
    pub fn connect_and_open(&mut self, model: &str) {
        self.model = model.to_owned();
        self.start(Some(model));
    }

    fn start(&mut self, model: Option<&str>) {
        self.conn = Conn::Idle;
        self.bytes_window.clear();
        let address = self.address.trim().to_owned();
        // A malformed address is refused here, once, instead of being retried.
        if let Err(e) = Endpoint::parse(&address) {
            self.error = Some(format!("connect: {e}"));
            self.status = "not connected".into();
            return;
        }
        let stream = LiveStream::new(&address, model.map(str::to_owned), CLIENT_NAME);
        let mut stream = if model.is_some() {
            stream
        } else {
            stream.wait_for_open()
        };
        stream.set_light(self.light);
        if !self.token.trim().is_empty() {
            stream.set_token(Some(self.token.trim().to_owned()));
        }
        self.status = format!("connecting to {address}…");
        self.error = None;
        self.conn = Conn::Live {
            stream: Box::new(stream.first_connect_fatal()),
            since: Instant::now(),
        };
        // Opens the link and queues Hello now, not at the next frame.
        self.pump(None, None, None);
    }

    /// Abandons a connect in progress.
    pub fn cancel(&mut self) {
        if self.is_connecting() {
            self.conn = Conn::Idle;
            self.status = "connect cancelled".into();
        }
    }

    /// Asks for `name`; it appears (camera refitted) in a later [`Controller::pump`].
    pub fn open(&mut self, name: &str) {
        self.model = name.to_owned();
        let connected = self.is_connected();
        let Conn::Live { stream, .. } = &mut self.conn else {
            self.error = Some("not connected: connect first, then pick a model".into());
            return;
        };
        if !connected {
            self.error = Some("not connected yet: wait for the server's model list".into());
            return;
        }
        stream.request_open(name);
        self.status = format!("opening {name}…");
    }

    /// Advances the connection: (re)connects, greets, applies waiting Updates (mirrored into
    /// `store`), and sends `view` when the camera moved or the last answer left work, and a
    /// View is due. With `wait`, waits up to that long for the next message first (headless
    /// use; the UI passes `None`).
    pub fn pump(
        &mut self,
        wait: Option<Duration>,
        store: Option<&mut NodeStore>,
        view: Option<ViewRequest>,
    ) -> Pumped {
        let mut out = Pumped::default();
        let now_ms = self.now_ms();
        let Conn::Live { stream, .. } = &mut self.conn else {
            return out;
        };
        if let Some(w) = wait {
            stream.wait(w, now_ms);
        }
        let now_ms = self.epoch.elapsed().as_secs_f64() * 1e3;
        let mut connect = |url: &str| {
            Link::open(url)
                .map(LinkTransport::new)
                .map_err(|e| e.to_string())
        };
        stream.tick(now_ms, &mut connect);
        if let Status::Failed(why) = stream.status().clone() {
            self.error = Some(why);
            self.status = "not connected; the last cut stays on screen".into();
            self.conn = Conn::Idle;
            return out;
        }
        if stream.models != self.models {
            self.models.clone_from(&stream.models);
            if !self.models.iter().any(|m| m.name == self.model)
                && let Some(m) = self.models.first()
            {
                self.model = m.name.clone();
            }
        }
        if stream.take_opened().is_some() {
            out.model_opened = true;
            self.camera_dirty = true;
        }
        out.cut_changed = stream.take_cut_changed() || out.model_opened;
        self.status = status_line(stream);
        // A live stream shows why it is reconnecting; once streaming again, nothing.
        self.error = match stream.status() {
            Status::Streaming | Status::Connected => None,
            _ => stream.last_error.clone(),
        };
        if let (Some(store), Some(session)) = (store, stream.session()) {
            if out.model_opened {
                store.clear();
            }
            if out.cut_changed {
                let r = sync_store(store, session);
                if let Some((id, why)) = r.failed.first() {
                    self.error = Some(format!(
                        "{} nodes not drawn (first {id:?}: {why})",
                        r.failed.len()
                    ));
                }
            }
        }
        if let Some(v) = view
            && stream.view_due(self.camera_dirty, now_ms)
            && stream
                .send_view(now_ms, &v.camera, v.viewport_px, v.mode, v.budget_bytes)
                .is_some()
        {
            self.camera_dirty = false;
        }
        let total = stream.bytes_in();
        self.measure_bytes(total);
        out
    }

    /// Bytes per second received over the last two seconds.
    fn measure_bytes(&mut self, total: u64) {
        let now = Instant::now();
        let w = &mut self.bytes_window;
        w.push((now, total));
        w.retain(|(t, _)| now.duration_since(*t) < Duration::from_secs(2));
        if let (Some(a), Some(b)) = (w.first(), w.last()) {
            let dt = b.0.duration_since(a.0).as_secs_f64();
            self.bytes_per_s = if dt > 0.0 {
                b.1.saturating_sub(a.1) as f64 / dt
            } else {
                0.0
            };
        }
    }
}

/// The status line for where the stream is.
fn status_line(stream: &ViewerStream) -> String {
    let resumed = match stream.totals.resumes {
        0 => String::new(),
        n => format!(" · resumed {n}× after a lost connection"),
    };
    match stream.status() {
        Status::Connecting | Status::Handshake => format!("connecting to {}…", stream.url()),
        Status::Connected => format!(
            "connected to {} ({} models)",
            stream.server_name,
            stream.models.len()
        ),
        Status::Opening => format!("opening {}…", stream.wanted_model().unwrap_or("a model")),
        Status::Resuming => "resuming the session…".into(),
        Status::Streaming => match stream.info() {
            Some(info) => format!(
                "{}: {} nodes, {} input points{resumed}",
                info.name, info.nodes, info.input_points
            ),
            None => format!("streaming{resumed}"),
        },
        Status::Reconnecting { attempt } => format!(
            "connection lost: reconnecting (attempt {attempt}); the last cut stays on screen"
        ),
        Status::Failed(why) => format!("failed: {why}"),
    }
}

#[cfg(test)]
mod tests;
