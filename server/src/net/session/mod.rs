//! Per-connection session logic, the same over TCP and WebSocket: the stream headers
//! (`handshake.rs`), admission against the client limit, Hello → Welcome, OpenModel/Resume →
//! ModelInfo + Update, rate-limited View → `CutMirror::apply_view` → Update, Ping → Pong, Bye. Every bad input ends in an Error message
//! and/or a close of this session only; nothing here can panic on what a client sends.

use std::net::SocketAddr;
use std::sync::Arc;

use cas_protocol::msg::{
    ClientMsg, ErrorCode, MAX_NAME_BYTES, PROTOCOL_VERSION, ServerMsg, Update, View, encode_server,
};
use tokio::sync::{OwnedSemaphorePermit, watch};
use tokio::time::{Instant, sleep_until, timeout_at};

mod refine;
mod shadows;

use super::limits::TokenBucket;
use super::transport::{RecvError, SendError, Transport};
use super::{ModelEntry, ServerState};
use crate::cut::CutMirror;

/// Whether the session goes on after handling a message.
enum Flow {
    Continue,
    Close,
}

/// The model a session has open and its mirror of the client's cut.
struct OpenModel {
    entry: Arc<ModelEntry>,
    mirror: CutMirror,
}

struct Session<T> {
    transport: T,
    state: Arc<ServerState>,
    peer: SocketAddr,
    greeted: bool,
    /// The client reads packed Updates (it said so in Hello).
    packed_updates: bool,
    open: Option<OpenModel>,
    view_bucket: TokenBucket,
    message_bucket: TokenBucket,
    open_bucket: TokenBucket,
    /// Models opened or resumed so far (ModelInfo sent).
    models_started: u64,
    /// A place among its address's sessions, taken at Hello.
    address_slot: Option<super::AddressSlot>,
    /// The newest View not yet refined (rate limit); older ones are dropped on arrival.
    pending_view: Option<View>,
    /// A place under `max_clients`, taken at Hello and held until the session ends.
    permit: Option<OwnedSemaphorePermit>,
    /// A place among its address's handshakes, held until Hello is answered.
    handshake: Option<super::HandshakeSlot>,
    /// The light the client asked for, and what of it was sent.
    shadows: Option<shadows::SessionShadows>,
    /// Progress of that light's computation (kept apart so `select!` can borrow it alone).
    shadow_progress: Option<watch::Receiver<usize>>,
    /// What the client's token grants (tokens on); `None` when the server needs none.
    grant: Option<super::token::Grant>,
}

/// Runs one client connection to its end. `transport_name` only labels logs.
pub(crate) async fn serve_connection<T: Transport>(
    mut transport: T,
    state: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
    peer: SocketAddr,
    transport_name: &'static str,
) {
    let Some(handshake) = state.begin_handshake(peer.ip()) else {
        refuse_handshake(&state, peer, transport_name);
        transport.close().await;
        return;
    };
    serve_admitted(transport, handshake, state, shutdown, peer, transport_name).await;
}

/// A place among `peer`'s handshakes for a connection that has work to do before it has a
/// transport (a TLS handshake); `None`, counted, when the address has too many.
pub(crate) fn handshake_slot(
    state: &ServerState,
    peer: SocketAddr,
) -> Option<super::HandshakeSlot> {
    let slot = state.begin_handshake(peer.ip());
    if slot.is_none() {
        refuse_handshake(state, peer, "tls");
    }
    slot
}

fn refuse_handshake(state: &ServerState, peer: SocketAddr, transport_name: &'static str) {
    tracing::debug!(%peer, transport_name, "refused: too many handshakes from this address");
    state.metrics.handshake_refused();
}

/// [`serve_connection`] for a connection that already holds its handshake place.
pub(crate) async fn serve_admitted<T: Transport>(
    mut transport: T,
    handshake: super::HandshakeSlot,
    state: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
    peer: SocketAddr,
    transport_name: &'static str,
) {
    if !super::handshake::exchange_headers(&mut transport, &state, peer, transport_name).await {
        transport.close().await;
        return;
    }
    let _gauge = state.metrics.session_started();
    tracing::debug!(%peer, transport_name, "session started");
    let limits = &state.limits;
    let mut session = Session {
        view_bucket: TokenBucket::new(limits.views_per_sec, limits.view_burst),
        message_bucket: TokenBucket::new(limits.messages_per_sec, limits.message_burst),
        open_bucket: TokenBucket::new(limits.opens_per_sec, limits.open_burst),
        models_started: 0,
        address_slot: None,
        transport,
        state: Arc::clone(&state),
        peer,
        greeted: false,
        packed_updates: false,
        open: None,
        pending_view: None,
        permit: None,
        handshake: Some(handshake),
        shadows: None,
        shadow_progress: None,
        grant: None,
    };
    session.run(shutdown).await;
    session.transport.close().await;
    drop(session.permit.take());
    tracing::debug!(%peer, transport_name, "session ended");
}

pub(super) fn error_msg(code: ErrorCode, message: impl Into<String>) -> ServerMsg {
    ServerMsg::Error {
        code,
        message: message.into(),
    }
}

impl<T: Transport> Session<T> {
    async fn run(&mut self, mut shutdown: watch::Receiver<bool>) {
        let idle_timeout = self.state.limits.idle_timeout;
        let mut idle_deadline = Instant::now() + idle_timeout;
        let handshake_deadline = Instant::now() + self.state.limits.handshake_timeout;
        loop {
            let now = Instant::now();
            let view_due = match self.pending_view {
                Some(_) => self.view_bucket.next_token_at(now),
                None => now + idle_timeout,
            };
            let flow = tokio::select! {
                biased;
                () = super::stopped(&mut shutdown) => {
                    let _ = self.send(&ServerMsg::Bye).await;
                    Flow::Close
                }
                () = shadows::progressed(&mut self.shadow_progress) => self.send_shadows().await,
                () = sleep_until(view_due), if self.pending_view.is_some() => {
                    match self.pending_view.take() {
                        Some(view) if self.view_bucket.try_take(Instant::now()) => {
                            self.refine(&view).await
                        }
                        other => {
                            self.pending_view = other;
                            Flow::Continue
                        }
                    }
                }
                received = timeout_at(
                    if self.greeted { idle_deadline } else { idle_deadline.min(handshake_deadline) },
                    self.transport.recv(),
                ) => match received {
                    Err(_) if !self.greeted => {
                        tracing::debug!(peer = %self.peer, "no Hello within the handshake timeout");
                        Flow::Close
                    }
                    Err(_) => {
                        tracing::debug!(peer = %self.peer, "idle timeout");
                        let _ = self.send(&ServerMsg::Bye).await;
                        Flow::Close
                    }
                    Ok(Ok(None)) => Flow::Close,
                    Ok(Ok(Some((msg, wire_bytes)))) => {
                        idle_deadline = Instant::now() + idle_timeout;
                        self.state.metrics.add_received(wire_bytes);
                        self.handle(msg).await
                    }
                    Ok(Err(e)) => self.recv_failed(e).await,
                }
            };
            if matches!(flow, Flow::Close) {
                return;
            }
        }
    }

    /// Sends one message; a failed send means the peer is gone.
    async fn send(&mut self, msg: &ServerMsg) -> Result<(), SendError> {
        self.send_payload(encode_server(msg)?).await
    }

    /// Sends one encoded message.
    async fn send_payload(&mut self, payload: Vec<u8>) -> Result<(), SendError> {
        match self.transport.send_payload(payload).await {
            Ok(bytes) => {
                self.state.metrics.add_sent(bytes);
                Ok(())
            }
            Err(e) => {
                tracing::debug!(peer = %self.peer, "send failed: {e}");
                Err(e)
            }
        }
    }

    /// Sends an Error; `Flow::Close` if the peer is gone or `close` asks for it.
    async fn fail(&mut self, code: ErrorCode, message: impl Into<String>, close: bool) -> Flow {
        let message = message.into();
        tracing::debug!(peer = %self.peer, ?code, "{message}");
        self.state.metrics.error(code);
        match self.send(&error_msg(code, message)).await {
            Ok(()) if !close => Flow::Continue,
            _ => Flow::Close,
        }
    }

    async fn recv_failed(&mut self, e: RecvError) -> Flow {
        let message = e.to_string();
        match e {
            RecvError::TooLarge { .. } => self.fail(ErrorCode::FrameTooLarge, message, true).await,
            RecvError::EmptyFrame | RecvError::Malformed(_) | RecvError::TextMessage => {
                self.fail(ErrorCode::Malformed, message, true).await
            }
            // Nothing useful can be said to a peer that stalls or vanished mid-frame.
            RecvError::FrameTimeout
            | RecvError::TruncatedFrame
            | RecvError::Io(_)
            | RecvError::WebSocket(_) => {
                tracing::debug!(peer = %self.peer, "closing: {message}");
                Flow::Close
            }
        }
    }

    async fn handle(&mut self, msg: ClientMsg) -> Flow {
        if !self.message_bucket.try_take(Instant::now()) {
            return self
                .fail(ErrorCode::RateLimited, "too many messages per second", true)
                .await;
        }
        if !self.greeted {
            return self.greet(msg).await;
        }
        match msg {
            ClientMsg::Hello { .. } => {
                self.fail(ErrorCode::Malformed, "duplicate Hello", false)
                    .await
            }
            ClientMsg::OpenModel { .. } | ClientMsg::Resume { .. }
                if !self.open_bucket.try_take(Instant::now()) =>
            {
                self.fail(
                    ErrorCode::RateLimited,
                    "too many model opens per second; the session keeps what it has open",
                    false,
                )
                .await
            }
            ClientMsg::OpenModel { name } => {
                let started = self.models_started;
                let flow = self.open_model(&name).await;
                self.refund_failed_open(started);
                flow
            }
            ClientMsg::Resume { model, cut, hollow } => {
                let started = self.models_started;
                let flow = self.resume(&model, &cut, &hollow).await;
                self.refund_failed_open(started);
                flow
            }
            ClientMsg::View(view) => self.view(view).await,
            ClientMsg::Ping { nonce } => self.reply(&ServerMsg::Pong { nonce }).await,
            ClientMsg::SetLight { seq, light } => self.set_light(seq, light).await,
            ClientMsg::Bye => {
                let _ = self.send(&ServerMsg::Bye).await;
                Flow::Close
            }
        }
    }

    async fn reply(&mut self, msg: &ServerMsg) -> Flow {
        match self.send(msg).await {
            Ok(()) => Flow::Continue,
            Err(_) => Flow::Close,
        }
    }

    async fn greet(&mut self, msg: ClientMsg) -> Flow {
        match msg {
            ClientMsg::Hello {
                version,
                client_name,
                packed_updates,
                token,
            } => {
                if version != PROTOCOL_VERSION {
                    let text =
                        format!("server speaks version {PROTOCOL_VERSION}, client {version}");
                    return self.fail(ErrorCode::BadVersion, text, true).await;
                }
                if client_name.len() > MAX_NAME_BYTES {
                    // Refused before it reaches a log line.
                    let text = format!(
                        "a client name of {} bytes (at most {MAX_NAME_BYTES})",
                        client_name.len()
                    );
                    return self.fail(ErrorCode::Malformed, text, true).await;
                }
                if let Some(key) = &self.state.tokens {
                    match key.verify(token.as_deref(), std::time::SystemTime::now()) {
                        Ok(grant) => self.grant = Some(grant),
                        Err(e) => {
                            tracing::info!(peer = %self.peer, client_name, "refused: {e}");
                            return self
                                .fail(ErrorCode::Unauthorized, e.to_string(), true)
                                .await;
                        }
                    }
                }
                let Some(address_slot) = self.state.begin_session(self.peer.ip()) else {
                    tracing::info!(peer = %self.peer, client_name, "refused: too many sessions from this address");
                    return self
                        .fail(
                            ErrorCode::TooManyClients,
                            "this address has as many sessions as the server allows one address",
                            true,
                        )
                        .await;
                };
                self.address_slot = Some(address_slot);
                let Some(permit) = self.state.try_admit() else {
                    tracing::info!(peer = %self.peer, client_name, "refused: too many clients");
                    return self
                        .fail(
                            ErrorCode::TooManyClients,
                            "server is at its client limit",
                            true,
                        )
                        .await;
                };
                self.permit = Some(permit);
                tracing::debug!(peer = %self.peer, client_name, "hello");
                self.greeted = true;
                self.handshake = None;
                self.packed_updates = packed_updates && self.state.packed_updates;
                let welcome = ServerMsg::Welcome {
                    version: PROTOCOL_VERSION,
                    server_name: self.state.server_name.clone(),
                    models: self
                        .state
                        .models()
                        .filter(|m| self.grant.as_ref().is_none_or(|g| g.allows(&m.info.name)))
                        .map(|m| m.summary.clone())
                        .collect(),
                    packed_updates: self.packed_updates,
                };
                self.reply(&welcome).await
            }
            ClientMsg::Bye => Flow::Close,
            _ => {
                self.fail(
                    ErrorCode::Malformed,
                    "the first message must be Hello",
                    true,
                )
                .await
            }
        }
    }

    /// An open that was refused (unknown model, bad Resume, no grant) sent an Error and no
    /// model data, so it costs nothing from the open rate.
    fn refund_failed_open(&mut self, started_before: u64) {
        if self.models_started == started_before {
            self.open_bucket.refund();
        }
    }

    /// The model `name`, if this session may open it; otherwise the Error is sent. With
    /// tokens on, a model the token does not grant is refused whether or not it exists, so
    /// names are not probed.
    async fn model_for(&mut self, name: &str) -> Result<Arc<ModelEntry>, Flow> {
        if let Some(grant) = &self.grant
            && let Err(e) = grant.check(name, std::time::SystemTime::now())
        {
            tracing::info!(peer = %self.peer, model = name, "refused: {e}");
            return Err(self
                .fail(ErrorCode::Unauthorized, e.to_string(), false)
                .await);
        }
        if name.len() > MAX_NAME_BYTES {
            // Not echoed: the answer must not be as large as the request.
            let text = format!(
                "a model name of {} bytes (at most {MAX_NAME_BYTES})",
                name.len()
            );
            return Err(self.fail(ErrorCode::UnknownModel, text, false).await);
        }
        match self.state.model(name) {
            Some(entry) => Ok(entry),
            None => Err(self
                .fail(
                    ErrorCode::UnknownModel,
                    format!("no model named {name:?}"),
                    false,
                )
                .await),
        }
    }

    async fn open_model(&mut self, name: &str) -> Flow {
        let entry = match self.model_for(name).await {
            Ok(entry) => entry,
            Err(flow) => return flow,
        };
        let started = Instant::now();
        let (mirror, update) = CutMirror::new(Arc::clone(&entry.served));
        self.start_model(entry, mirror, update, started).await
    }

    async fn resume(
        &mut self,
        name: &str,
        cut: &[cas_protocol::NodeId],
        hollow: &[cas_protocol::NodeId],
    ) -> Flow {
        let entry = match self.model_for(name).await {
            Ok(entry) => entry,
            Err(flow) => return flow,
        };
        let started = Instant::now();
        let resumed = if entry.info.nodes <= self.state.limits.inline_refine_max_nodes {
            CutMirror::resume(Arc::clone(&entry.served), cut, hollow)
        } else {
            // Rebuilding the mirror of a large cut is refinement-sized work: on the blocking
            // pool, under the same per-core slots as Views.
            let served = Arc::clone(&entry.served);
            let (cut, hollow) = (cut.to_vec(), hollow.to_vec());
            match self
                .on_refine_pool("resume", move || CutMirror::resume(served, &cut, &hollow))
                .await
            {
                Ok(resumed) => resumed,
                Err(flow) => return flow,
            }
        };
        match resumed {
            Ok((mirror, update)) => self.start_model(entry, mirror, update, started).await,
            Err(e) => self.fail(ErrorCode::BadResume, e.to_string(), false).await,
        }
    }

    /// ModelInfo (the startup phase), then the first Update of the new mirror.
    async fn start_model(
        &mut self,
        entry: Arc<ModelEntry>,
        mirror: CutMirror,
        update: Update,
        started: Instant,
    ) -> Flow {
        self.pending_view = None;
        self.open = None;
        // A light is for one model: the client sets it again for this one.
        self.shadows = None;
        self.shadow_progress = None;
        if let Flow::Close = self.check_memory(mirror.memory_bytes()).await {
            return Flow::Close;
        }
        self.models_started += 1;
        if self
            .send(&ServerMsg::ModelInfo(entry.info.clone()))
            .await
            .is_err()
        {
            return Flow::Close;
        }
        self.open = Some(OpenModel { entry, mirror });
        self.send_update(update, started).await
    }

    async fn check_memory(&mut self, used: usize) -> Flow {
        let cap = self.state.limits.session_memory_bytes;
        if used > cap {
            let text = format!("session needs {used} bytes, cap is {cap}");
            return self.fail(ErrorCode::MemoryLimit, text, true).await;
        }
        Flow::Continue
    }

    async fn view(&mut self, view: View) -> Flow {
        if self.open.is_none() {
            return self
                .fail(ErrorCode::NoModelOpen, "View before OpenModel", false)
                .await;
        }
        if let Err(e) = view.validate() {
            return self.fail(ErrorCode::BadView, e.to_string(), false).await;
        }
        let now = Instant::now();
        if self.pending_view.is_none() && self.view_bucket.try_take(now) {
            return self.refine(&view).await;
        }
        if self.pending_view.replace(view).is_some() {
            self.state.metrics.view_coalesced();
        }
        Flow::Continue
    }
}
