//! The viewer's connection controller, kept apart from egui and the GPU so it can be driven
//! (and tested) without a window: the connect dialog's state (idle → connecting… → connected,
//! with cancel), the model list from Welcome, opening a model, the rate-limited Views, and
//! mirroring Updates into a node store. Nothing here blocks unless the caller asks to wait.
//! Every failure — a bad address, a refused connect, a failed handshake, a server Error, bad
//! server data — becomes the visible `error` text and drops the stream; the last cut stays in
//! the store and a new connect starts from scratch, so the app stays usable.

use std::time::{Duration, Instant};

use cas_protocol::msg::{Camera, ModelSummary, ViewMode};

use super::stream::{Connecting, Handshake, StreamClient, StreamError, sync_store};
use crate::render::NodeStore;

/// At most this many Views a second while the camera moves.
pub const VIEWS_PER_SECOND: f64 = 10.0;

/// The name the viewer gives the server in Hello.
pub const CLIENT_NAME: &str = "cas-desktop";

/// Where the connection stands.
#[derive(Default)]
pub enum Conn {
    #[default]
    Idle,
    Connecting {
        handshake: Connecting,
        since: Instant,
    },
    Connected(Box<StreamClient>),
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
    /// Open this model as soon as the handshake completes (the `--model` start-up option).
    open_after_connect: Option<String>,
    models_opened: u32,
    last_view: Option<Instant>,
    bytes_window: Vec<(Instant, u64)>,
    pub bytes_per_s: f64,
}

impl Controller {
    pub fn new(address: impl Into<String>) -> Self {
        Controller {
            address: address.into(),
            models: Vec::new(),
            model: String::new(),
            conn: Conn::Idle,
            error: None,
            status: "not connected".into(),
            camera_dirty: false,
            open_after_connect: None,
            models_opened: 0,
            last_view: None,
            bytes_window: Vec::new(),
            bytes_per_s: 0.0,
        }
    }

    pub fn client(&self) -> Option<&StreamClient> {
        match &self.conn {
            Conn::Connected(c) => Some(c),
            _ => None,
        }
    }

    pub fn is_connecting(&self) -> bool {
        matches!(self.conn, Conn::Connecting { .. })
    }

    /// Starts connecting to `address` (dropping any current connection) and returns at once.
    pub fn connect(&mut self) {
        self.conn = Conn::Idle;
        self.models_opened = 0;
        self.bytes_window.clear();
        match StreamClient::start(&self.address, CLIENT_NAME) {
            Ok(handshake) => {
                self.status = format!("connecting to {}…", handshake.link().endpoint.url);
                self.conn = Conn::Connecting {
                    handshake,
                    since: Instant::now(),
                };
            }
            Err(e) => self.fail_connect(e),
        }
    }

    /// [`Controller::connect`], then opens `model` once the server has answered.
    pub fn connect_and_open(&mut self, model: &str) {
        self.open_after_connect = Some(model.to_owned());
        self.model = model.to_owned();
        self.connect();
    }

    /// Abandons a connect in progress.
    pub fn cancel(&mut self) {
        if self.is_connecting() {
            self.conn = Conn::Idle;
            self.open_after_connect = None;
            self.status = "connect cancelled".into();
        }
    }

    /// Asks for `name`; it appears (camera refitted) in a later [`Controller::pump`].
    pub fn open(&mut self, name: &str) {
        self.model = name.to_owned();
        let Conn::Connected(client) = &mut self.conn else {
            self.error = Some("not connected: connect first, then pick a model".into());
            return;
        };
        match client.request_open(name) {
            Ok(()) => self.status = format!("opening {name}…"),
            Err(e) => self.fail(e),
        }
    }

    fn fail_connect(&mut self, e: StreamError) {
        self.error = Some(format!("connect: {e}"));
        self.status = "not connected".into();
        self.conn = Conn::Idle;
        self.open_after_connect = None;
    }

    /// Shows the error and drops the stream; the store keeps the last cut.
    fn fail(&mut self, e: StreamError) {
        self.error = Some(e.to_string());
        self.status = "disconnected after an error; the last cut stays on screen".into();
        self.conn = Conn::Idle;
    }

    /// Advances the connection: completes a handshake, applies waiting Updates (mirrored into
    /// `store`), and sends `view` when the camera moved and a View is due. With `wait`, waits
    /// up to that long for the next message first (headless use; the UI passes `None`).
    pub fn pump(
        &mut self,
        wait: Option<Duration>,
        store: Option<&mut NodeStore>,
        view: Option<ViewRequest>,
    ) -> Pumped {
        let mut out = Pumped::default();
        match std::mem::take(&mut self.conn) {
            Conn::Idle => {}
            Conn::Connecting { handshake, since } => match handshake.poll(wait) {
                Ok(Handshake::Waiting(handshake)) => {
                    self.conn = Conn::Connecting { handshake, since }
                }
                Ok(Handshake::Done(client)) => self.connected(client),
                Err(e) => self.fail_connect(e),
            },
            Conn::Connected(client) => {
                self.conn = Conn::Connected(client);
                out = self.stream(wait, store, view);
            }
        }
        out
    }

    fn connected(&mut self, client: Box<StreamClient>) {
        self.status = format!(
            "connected to {} ({} models)",
            client.server_name,
            client.models.len()
        );
        self.models = client.models.clone();
        if !self.models.iter().any(|m| m.name == self.model)
            && let Some(m) = self.models.first()
        {
            self.model = m.name.clone();
        }
        self.error = None;
        self.conn = Conn::Connected(client);
        if let Some(name) = self.open_after_connect.take() {
            self.open(&name);
        }
    }

    fn stream(
        &mut self,
        wait: Option<Duration>,
        store: Option<&mut NodeStore>,
        view: Option<ViewRequest>,
    ) -> Pumped {
        let mut out = Pumped::default();
        let Conn::Connected(client) = &mut self.conn else {
            return out;
        };
        let applied = match client.poll(wait) {
            Ok(n) => n,
            Err(e) => {
                self.fail(e);
                return out;
            }
        };
        if client.models_opened() != self.models_opened {
            self.models_opened = client.models_opened();
            out.model_opened = true;
            self.camera_dirty = true;
            if let Some(info) = client.info() {
                self.status = format!(
                    "{}: {} nodes, {} input points",
                    info.name, info.nodes, info.input_points
                );
            }
        }
        out.cut_changed = out.model_opened || applied > 0;
        if let (Some(store), Some(session)) = (store, client.session()) {
            if out.model_opened {
                store.clear();
            }
            if out.model_opened || applied > 0 {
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
            && let Err(e) = self.send_view_if_due(v)
        {
            self.fail(e);
            return out;
        }
        self.measure_bytes();
        out
    }

    fn send_view_if_due(&mut self, v: ViewRequest) -> Result<(), StreamError> {
        let Conn::Connected(client) = &mut self.conn else {
            return Ok(());
        };
        let due = self
            .last_view
            .is_none_or(|t| t.elapsed().as_secs_f64() >= 1.0 / VIEWS_PER_SECOND);
        if client.session().is_some() && self.camera_dirty && due && client.views_in_flight() < 2 {
            client.send_view(&v.camera, v.viewport_px, v.mode, v.budget_bytes)?;
            self.camera_dirty = false;
            self.last_view = Some(Instant::now());
        }
        Ok(())
    }

    /// Bytes per second received over the last two seconds.
    fn measure_bytes(&mut self) {
        let Some(client) = self.client() else { return };
        let (now, total) = (Instant::now(), client.link().bytes_in());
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

#[cfg(test)]
mod tests;
