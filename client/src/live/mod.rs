//! The streaming client of the interactive front ends (the browser page and the desktop
//! viewer) as a state machine driven once a frame, never waiting: it
//! connects, greets (Hello → Welcome), opens the model (OpenModel → ModelInfo + first Update),
//! reports the camera as Views and applies every Update to the [`ClientSession`]. When the
//! link drops it shows "reconnecting", retries with a growing delay and, once the server is
//! back, sends the session's Resume — its cut by id — so no node it holds is sent again. The
//! socket is behind [`Transport`] so the same logic runs against a scripted server in native
//! tests; time comes in as milliseconds. The browser drives it over the page's WebSocket, the
//! desktop viewer over its [`Link`](crate::app::link::Link) (TCP or WebSocket).

#[cfg(not(target_arch = "wasm32"))]
mod async_transport;
#[cfg(not(target_arch = "wasm32"))]
mod link_transport;
#[cfg(target_arch = "wasm32")]
mod web_transport;

#[cfg(not(target_arch = "wasm32"))]
pub use async_transport::AsyncTransport;
#[cfg(not(target_arch = "wasm32"))]
pub use link_transport::LinkTransport;

mod resent;
mod status;
mod transport;

use std::collections::HashSet;

use cas_protocol::NodeId;

pub use status::{Answer, Status, StreamTotals};
pub use transport::{LinkPhase, Transport};

use crate::session::{ClientSession, SessionError};
use cas_protocol::msg::{
    Camera, ClientMsg, ErrorCode, ModelInfo, ModelSummary, ServerMsg, Update, View, ViewMode,
};
use cas_protocol::quant::ModelKind;
use resent::{held_ids, resent_bytes};

/// At most this many Views a second, for every front end.
pub const VIEWS_PER_SECOND: f64 = 10.0;

/// Retry delays grow from this, doubling, up to [`RETRY_MAX_MS`].
pub const RETRY_FIRST_MS: f64 = 250.0;
pub const RETRY_MAX_MS: f64 = 2000.0;

/// See the module docs.
pub struct LiveStream<T: Transport> {
    url: String,
    wanted_model: Option<String>,
    /// Open a model as soon as the server has greeted (`wanted_model`, or the first
    /// statistical one); otherwise wait for [`LiveStream::request_open`].
    open_on_welcome: bool,
    /// Give up (`Failed`) when the first connection fails before any Welcome, instead of
    /// retrying: a front end where the user typed the address wants to hear it is wrong.
    first_connect_fatal: bool,
    client_name: String,
    /// Sent in Hello, for a server that needs one (`cas-server serve --token-key`).
    token: Option<String>,
    /// The server's Error that ended the stream, if one did.
    refused: Option<ErrorCode>,
    last_view_ms: f64,
    transport: Option<T>,
    hello_sent: bool,
    status: Status,
    retry_at_ms: f64,
    attempt: u32,
    session: Option<ClientSession>,
    pub models: Vec<ModelSummary>,
    pub server_name: String,
    next_view_seq: u32,
    /// Views sent and not answered yet: sequence number and when it was sent.
    in_flight: Vec<(u32, f64)>,
    /// View to answering Update, of the last View answered.
    pub last_latency_ms: Option<f64>,
    last_sent_seq: Option<u32>,
    last_answer: Option<Answer>,
    closed_bytes_in: u64,
    closed_bytes_out: u64,
    pub totals: StreamTotals,
    /// Retry delays: the first, doubling up to the largest.
    retry_ms: (f64, f64),
    /// Nodes held before a fresh reopen; their payload counts as resent.
    held_before_reopen: HashSet<NodeId>,
    /// A streaming session lost its link and has not streamed since.
    recovering: bool,
    cut_changed: bool,
    opened: Option<ModelInfo>,
    pub last_error: Option<String>,
    /// When the first Update was applied (the `now_ms` of that tick).
    pub first_update_ms: Option<f64>,
    /// The light the front end wants shadows from, asked for again after every (re)open.
    light: Option<cas_protocol::msg::LightRequest>,
    /// A light change not sent yet (a dragged slider changes it every frame; the server
    /// hears at most [`LIGHTS_PER_SECOND`] of them), and when the last one went out.
    light_pending: bool,
    last_light_ms: f64,
}

/// SetLight messages a stream sends per second at most; the last change always goes out.
pub const LIGHTS_PER_SECOND: f64 = 5.0;

static DEFAULT_TOKEN: std::sync::RwLock<Option<String>> = std::sync::RwLock::new(None);

/// The access token every stream made after this call sends in Hello (the command line's
/// `--token`); a front end with its own source (the page's address) uses
/// [`LiveStream::set_token`] instead.
pub fn set_default_token(token: Option<String>) {
    *DEFAULT_TOKEN.write().unwrap_or_else(|e| e.into_inner()) = token;
}

fn default_token() -> Option<String> {
    DEFAULT_TOKEN
        .read()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
}

impl<T: Transport> LiveStream<T> {
    pub fn new(url: &str, model: Option<String>, client_name: &str) -> Self {
        LiveStream {
            url: url.to_owned(),
            wanted_model: model,
            open_on_welcome: true,
            first_connect_fatal: false,
            client_name: client_name.to_owned(),
            token: default_token(),
            refused: None,
            last_view_ms: f64::NEG_INFINITY,
            transport: None,
            hello_sent: false,
            status: Status::Connecting,
            retry_at_ms: 0.0,
            attempt: 0,
            session: None,
            models: Vec::new(),
            server_name: String::new(),
            next_view_seq: 1,
            in_flight: Vec::new(),
            last_latency_ms: None,
            last_sent_seq: None,
            last_answer: None,
            closed_bytes_in: 0,
            closed_bytes_out: 0,
            totals: StreamTotals::default(),
            retry_ms: (RETRY_FIRST_MS, RETRY_MAX_MS),
            held_before_reopen: HashSet::new(),
            recovering: false,
            cut_changed: false,
            opened: None,
            last_error: None,
            first_update_ms: None,
            light: None,
            light_pending: false,
            last_light_ms: f64::NEG_INFINITY,
        }
    }

    /// The code of the server Error that ended the stream (`Status::Failed`), if it was one:
    /// a front end asks for a token on `Unauthorized`, say.
    pub fn refused(&self) -> Option<ErrorCode> {
        self.refused
    }

    /// The access token sent in the next Hello (every reconnect sends it again).
    pub fn set_token(&mut self, token: Option<String>) {
        self.token = token.filter(|t| !t.trim().is_empty());
    }

    /// Shadows from `light` (`None`: off): asked for on the next tick that the rate allows
    /// while a model is streaming, and again after every reconnect or reopen.
    pub fn set_light(&mut self, light: Option<cas_protocol::msg::LightRequest>) {
        if light == self.light {
            return;
        }
        self.light = light;
        self.light_pending = true;
        if self.status != Status::Streaming
            && light.is_none()
            && let Some(session) = self.session.as_mut()
        {
            // Nothing to tell a server we are not streaming from; just drop the values.
            let _ = session.set_light(None);
            self.light_pending = false;
        }
    }

    /// Sends the pending light change when streaming and the rate allows.
    fn flush_light(&mut self, now_ms: f64) {
        if !self.light_pending
            || self.status != Status::Streaming
            || now_ms - self.last_light_ms < 1e3 / LIGHTS_PER_SECOND
        {
            return;
        }
        let light = self.light;
        if let Some(session) = self.session.as_mut() {
            let msg = session.set_light(light);
            self.send(&msg);
            self.light_pending = false;
            self.last_light_ms = now_ms;
        }
    }

    /// The light asked for.
    pub fn light(&self) -> Option<&cas_protocol::msg::LightRequest> {
        self.light.as_ref()
    }

    /// Waits for [`LiveStream::request_open`] after the Welcome instead of opening a model.
    pub fn wait_for_open(mut self) -> Self {
        self.open_on_welcome = false;
        self
    }

    /// Retries after `first_ms`, doubling up to `max_ms` (default [`RETRY_FIRST_MS`],
    /// [`RETRY_MAX_MS`]).
    pub fn with_retry(mut self, first_ms: f64, max_ms: f64) -> Self {
        self.set_retry(first_ms, max_ms);
        self
    }

    pub fn set_retry(&mut self, first_ms: f64, max_ms: f64) {
        self.retry_ms = (first_ms, max_ms.max(first_ms));
    }

    /// Connections tried since the link was last streaming (0 while it is).
    pub fn attempt(&self) -> u32 {
        self.attempt
    }

    /// The newest View answered.
    pub fn last_answer(&self) -> Option<Answer> {
        self.last_answer
    }

    /// Whether View `seq` is still waiting for its Update.
    pub fn is_in_flight(&self, seq: u32) -> bool {
        self.in_flight.iter().any(|(s, _)| *s == seq)
    }

    /// The link, for a driver that moves its bytes (the async face).
    pub fn transport_mut(&mut self) -> Option<&mut T> {
        self.transport.as_mut()
    }

    /// Ends in `Failed` when the first connection fails before the server greeted.
    pub fn first_connect_fatal(mut self) -> Self {
        self.first_connect_fatal = true;
        self
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// The open model's info.
    pub fn info(&self) -> Option<&ModelInfo> {
        self.session.as_ref().map(ClientSession::info)
    }

    /// The model opened (or asked for) last.
    pub fn wanted_model(&self) -> Option<&str> {
        self.wanted_model.as_deref()
    }

    /// Opens `name` once greeted (at once if the server already has). A model reopened fresh
    /// comes back through [`LiveStream::take_opened`].
    pub fn request_open(&mut self, name: &str) {
        self.wanted_model = Some(name.to_owned());
        self.open_on_welcome = true;
        if matches!(
            self.status,
            Status::Connected | Status::Opening | Status::Streaming
        ) {
            self.open_fresh();
        }
    }

    /// Waits up to `timeout` for the link (or until the next retry is due); for headless
    /// drivers, which then [`LiveStream::tick`]. Native only: a page cannot block.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn wait(&mut self, timeout: std::time::Duration, now_ms: f64) {
        match self.transport.as_mut() {
            Some(t) => t.wait(timeout),
            None if !matches!(self.status, Status::Failed(_)) => {
                let until_retry = ((self.retry_at_ms - now_ms) / 1e3).max(0.0);
                std::thread::sleep(timeout.min(std::time::Duration::from_secs_f64(until_retry)));
            }
            None => {}
        }
    }

    /// Whether a View should go out now: streaming, the camera changed or the last answer
    /// left work to do, nothing in flight, and the View rate allows it.
    pub fn view_due(&self, camera_changed: bool, now_ms: f64) -> bool {
        self.status == Status::Streaming
            && (camera_changed || !self.settled())
            && self.in_flight.is_empty()
            && now_ms - self.last_view_ms >= 1e3 / VIEWS_PER_SECOND
    }

    pub fn status(&self) -> &Status {
        &self.status
    }

    pub fn session(&self) -> Option<&ClientSession> {
        self.session.as_ref()
    }

    /// Bytes received over all connections.
    pub fn bytes_in(&self) -> u64 {
        self.closed_bytes_in + self.transport.as_ref().map_or(0, T::bytes_in)
    }

    pub fn bytes_out(&self) -> u64 {
        self.closed_bytes_out + self.transport.as_ref().map_or(0, T::bytes_out)
    }

    /// Bytes received by the current connection alone.
    pub fn connection_bytes_in(&self) -> u64 {
        self.transport.as_ref().map_or(0, T::bytes_in)
    }

    pub fn views_in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// True once the cut changed since the last call (the renderer must re-sync).
    pub fn take_cut_changed(&mut self) -> bool {
        std::mem::take(&mut self.cut_changed)
    }

    /// The model info once a model has been opened fresh (not on Resume).
    pub fn take_opened(&mut self) -> Option<ModelInfo> {
        self.opened.take()
    }

    /// The newest View has been answered by a converged Update with nothing left to do.
    pub fn settled(&self) -> bool {
        self.in_flight.is_empty()
            && self.last_sent_seq.is_some()
            && self.last_answer.is_some_and(|a| {
                Some(a.view_seq) == self.last_sent_seq && a.converged && a.ops == 0
            })
    }

    /// When the stream next needs a tick without any socket event (a retry), in ms.
    pub fn wake_at_ms(&self) -> Option<f64> {
        matches!(
            self.status,
            Status::Reconnecting { .. } | Status::Connecting
        )
        .then_some(self.retry_at_ms)
        .filter(|_| self.transport.is_none())
    }

    /// Reports the camera; only while streaming. Returns the View's sequence number.
    pub fn send_view(
        &mut self,
        now_ms: f64,
        camera: &Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> Option<u32> {
        if self.status != Status::Streaming {
            return None;
        }
        let seq = self.next_view_seq;
        let view = View {
            seq,
            camera: *camera,
            viewport_px,
            mode,
            budget_bytes,
        };
        // A bad View (say a degenerate camera) is the caller's bug, not the link's: skip it.
        if let Err(e) = view.validate() {
            self.last_error = Some(format!("view not sent: {e}"));
            return None;
        }
        self.next_view_seq = seq.wrapping_add(1);
        self.last_view_ms = now_ms;
        self.send(&ClientMsg::View(view));
        self.in_flight.push((seq, now_ms));
        self.last_sent_seq = Some(seq);
        Some(seq)
    }

    /// Drives the stream: (re)connects when due, greets, drains every waiting message, and
    /// notices a lost link. `connect` opens a new transport to a URL.
    pub fn tick(&mut self, now_ms: f64, connect: &mut dyn FnMut(&str) -> Result<T, String>) {
        if matches!(self.status, Status::Failed(_)) {
            return;
        }
        if self.transport.is_none() {
            if now_ms < self.retry_at_ms {
                return;
            }
            match connect(&self.url) {
                Ok(t) => {
                    self.transport = Some(t);
                    self.hello_sent = false;
                    self.totals.connections += 1;
                }
                Err(e) => return self.lost(now_ms, e),
            }
        }
        let phase = self.transport.as_ref().map(T::phase);
        match phase {
            Some(LinkPhase::Open) if !self.hello_sent => {
                self.hello_sent = true;
                if self.status == Status::Connecting {
                    self.status = Status::Handshake;
                }
                self.send(&ClientMsg::hello_with_token(
                    self.client_name.clone(),
                    self.token.clone(),
                ));
            }
            Some(LinkPhase::Closed(why)) => {
                // Whatever arrived before the close is still worth applying.
                self.drain(now_ms);
                if matches!(self.status, Status::Failed(_)) {
                    return;
                }
                return self.lost(now_ms, why);
            }
            _ => {}
        }
        self.drain(now_ms);
        self.flush_light(now_ms);
    }

    fn drain(&mut self, now_ms: f64) {
        while let Some(t) = self.transport.as_mut() {
            // What follows a fatal message (the close after an Error, say) changes nothing.
            if matches!(self.status, Status::Failed(_)) {
                break;
            }
            let Some(msg) = t.try_recv() else { break };
            match msg {
                Ok(msg) => self.handle(msg, now_ms),
                Err(e) => return self.lost(now_ms, e),
            }
        }
    }

    fn send(&mut self, msg: &ClientMsg) {
        if let Some(t) = self.transport.as_mut()
            && let Err(e) = t.send(msg)
        {
            // The close event follows; tick turns it into a reconnect.
            self.last_error = Some(format!("send: {e}"));
        }
    }

    /// The link is gone: keep the session (its cut is what Resume sends) and retry later.
    fn lost(&mut self, now_ms: f64, why: String) {
        if let Some(t) = self.transport.take() {
            self.closed_bytes_in += t.bytes_in();
            self.closed_bytes_out += t.bytes_out();
        }
        self.in_flight.clear();
        self.recovering |= self.session.is_some();
        self.attempt += 1;
        let (first_ms, max_ms) = self.retry_ms;
        let delay = (first_ms * 2f64.powi(self.attempt.min(16) as i32 - 1)).min(max_ms);
        self.retry_at_ms = now_ms + delay;
        let ever_connected = self.totals.updates > 0 || !self.models.is_empty();
        if !ever_connected && self.first_connect_fatal {
            self.last_error = Some(why.clone());
            self.status = Status::Failed(why);
            return;
        }
        self.status = if ever_connected {
            Status::Reconnecting {
                attempt: self.attempt,
            }
        } else {
            Status::Connecting
        };
        self.last_error = Some(why);
    }

    fn fail(&mut self, why: String) {
        if let Some(t) = self.transport.as_mut() {
            let _ = t.send(&ClientMsg::Bye);
        }
        self.status = Status::Failed(why);
    }

    fn open_fresh(&mut self) {
        let name = match &self.wanted_model {
            Some(m) => m.clone(),
            None => match self
                .models
                .iter()
                .find(|m| m.kind == ModelKind::Statistical)
            {
                Some(m) => m.name.clone(),
                // Without ?model=, a statistical model first, else whatever there is.
                None => match self.models.first() {
                    Some(m) => m.name.clone(),
                    None => return self.fail("the server lists no model".into()),
                },
            },
        };
        // The same model opened afresh after a lost session (a refused Resume, a rebuild
        // under its name): what comes again of what was held counts as resent.
        if let Some(old) = self.session.take() {
            self.held_before_reopen = if old.info().name == name {
                held_ids(&old)
            } else {
                HashSet::new()
            };
        }
        // Views of the model before are answered (if at all) before its ModelInfo, and
        // dropped: they must not count as in flight for the new one.
        self.in_flight.clear();
        self.last_sent_seq = None;
        self.last_answer = None;
        self.status = Status::Opening;
        self.send(&ClientMsg::OpenModel { name });
    }

    fn handle(&mut self, msg: ServerMsg, now_ms: f64) {
        match msg {
            ServerMsg::Welcome {
                server_name,
                models,
                ..
            } => {
                self.server_name = server_name;
                self.models = models;
                let held = self
                    .session
                    .as_ref()
                    .map(|s| (s.info().name.clone(), s.resume_request()));
                match held {
                    Some((_, Some(resume))) => {
                        self.status = Status::Resuming;
                        self.send(&resume);
                    }
                    // A session without a cut to resume (none arrived yet, or the last
                    // Update failed with elided records in it): the same model, afresh.
                    Some((name, None)) => {
                        self.wanted_model.get_or_insert(name);
                        self.open_fresh();
                    }
                    None if self.open_on_welcome => self.open_fresh(),
                    None => self.status = Status::Connected,
                }
            }
            ServerMsg::ModelInfo(info) => {
                if self.status == Status::Resuming {
                    if self.session.as_ref().is_some_and(|s| s.info() == &info) {
                        return;
                    }
                    // The model changed under the same name: the held cut means nothing now.
                    return self.open_fresh();
                }
                self.session = Some(ClientSession::new(info.clone()));
                self.last_answer = None;
                self.last_sent_seq = None;
                self.cut_changed = true;
                self.opened = Some(info);
            }
            ServerMsg::Update(update) => self.apply(&update, now_ms),
            ServerMsg::Error { code, message } => self.server_error(code, message, now_ms),
            ServerMsg::Pong { .. } => {}
            ServerMsg::Shadows(update) => {
                let Some(session) = self.session.as_mut() else {
                    return self.lost(now_ms, "shadows before any model was opened".into());
                };
                match session.apply_shadows(&update) {
                    Ok(n) => {
                        self.totals.shadow_values += n as u64;
                        // The stores mirror visibility as they mirror the cut.
                        if n > 0 {
                            self.cut_changed = true;
                        }
                    }
                    Err(e) => self.lost(now_ms, format!("bad shadows: {e}")),
                }
            }
            ServerMsg::Bye => self.lost(now_ms, "the server said Bye".into()),
        }
    }

    fn apply(&mut self, update: &Update, now_ms: f64) {
        let Some(session) = self.session.as_mut() else {
            // The answer to a Resume that was abandoned for a fresh open.
            if self.status == Status::Opening {
                return;
            }
            return self.lost(now_ms, "an Update before any model was opened".into());
        };
        if !self.held_before_reopen.is_empty() {
            self.totals.resent_payload_bytes += resent_bytes(&self.held_before_reopen, update);
        }
        match session.apply(update) {
            Ok(applied) => {
                let t = &mut self.totals;
                t.updates += 1;
                t.ops += applied.ops as u64;
                t.splits += applied.splits as u64;
                t.merges += applied.merges as u64;
                t.payload_bytes += applied.payload_bytes as u64;
                self.first_update_ms.get_or_insert(now_ms);
                if applied.ops > 0 {
                    self.cut_changed = true;
                }
                if std::mem::take(&mut self.recovering) {
                    self.totals.resumes += 1;
                }
                if self.status == Status::Resuming {
                    // The View in flight when the link dropped was lost: report the camera anew.
                    self.last_answer = None;
                    self.last_sent_seq = None;
                }
                let reopened = self.status != Status::Streaming;
                self.status = Status::Streaming;
                if reopened && self.light.is_some() {
                    // A server session starts without a light: ask for it again.
                    self.light_pending = true;
                    self.last_light_ms = f64::NEG_INFINITY;
                    self.flush_light(now_ms);
                }
                self.attempt = 0;
                // The server may coalesce Views: an Update answers its View and all before it.
                if let Some(pos) = self
                    .in_flight
                    .iter()
                    .position(|(s, _)| *s == update.view_seq)
                {
                    let (_, sent_ms) = self.in_flight[pos];
                    self.last_latency_ms = Some(now_ms - sent_ms);
                    self.in_flight.drain(..=pos);
                    self.last_answer = Some(Answer {
                        view_seq: update.view_seq,
                        converged: update.converged,
                        ops: update.ops.len(),
                    });
                }
            }
            // A codec this client cannot decode would fail the same way after every Resume.
            Err(e @ SessionError::UnusableCodec { .. }) => self.fail(e.to_string()),
            // The ops before the bad one were applied and the cut is still a valid cut:
            // reconnect and Resume with it (the server re-validates it).
            Err(e) => {
                self.cut_changed = true;
                self.lost(now_ms, format!("bad update: {e}"));
            }
        }
    }

    fn server_error(&mut self, code: ErrorCode, message: String, now_ms: f64) {
        let text = format!("server: {code:?}: {message}");
        match code {
            ErrorCode::BadResume => {
                // The server no longer knows this cut (say, a rebuilt model): start over.
                self.last_error = Some(text);
                self.open_fresh();
            }
            // Retrying would be refused the same way.
            ErrorCode::BadVersion | ErrorCode::UnknownModel | ErrorCode::Unauthorized => {
                self.refused = Some(code);
                self.fail(text)
            }
            ErrorCode::TooManyClients | ErrorCode::MemoryLimit | ErrorCode::Internal => {
                self.lost(now_ms, text)
            }
            ErrorCode::BadLight => {
                // The stream goes on without shadows; asking again would be refused again.
                self.light = None;
                if let Some(session) = self.session.as_mut() {
                    let _ = session.set_light(None);
                }
                self.last_error = Some(text);
            }
            _ => self.last_error = Some(text),
        }
    }
}

#[cfg(test)]
mod tests;
