//! The viewer's streaming client, independent of any UI and of the transport (the [`Link`]
//! carries TCP or WebSocket): handshake (Hello → Welcome, OpenModel → ModelInfo + first
//! Update), each step available without blocking ([`StreamClient::start`],
//! [`StreamClient::request_open`]) for the UI and blocking for headless tools; camera reports
//! as Views; Updates applied to the [`ClientSession`] (which checks every op and the cut
//! digest); and the node store of a renderer kept equal to the session's cut, one delta at a
//! time. [`StreamClient::converge`] drives it for a fixed camera until the server reports
//! convergence with no further ops.

use std::time::{Duration, Instant};

use cas_protocol::msg::{
    Camera, ClientMsg, ErrorCode, ModelInfo, ModelSummary, ServerMsg, Update, View, ViewMode,
};
use cas_protocol::{NodeId, SpNode};
use thiserror::Error;

use super::link::{Link, LinkError};
use crate::render::NodeStore;
use crate::session::{ClientSession, SessionError};

#[derive(Debug, Error)]
pub enum StreamError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("server error {code:?}: {message}")]
    Server { code: ErrorCode, message: String },
    #[error("unexpected message from the server: {0}")]
    Unexpected(String),
    #[error("timed out waiting for {0}")]
    Timeout(&'static str),
    #[error("bad update: {0}")]
    Session(#[from] SessionError),
    #[error("no model is open")]
    NoModel,
}

/// Totals since connecting.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StreamStats {
    pub updates: u64,
    pub splits: u64,
    pub merges: u64,
    pub payload_bytes: u64,
    /// Seconds between the last View and its Update.
    pub last_latency_s: f64,
}

pub struct StreamClient {
    link: Link,
    pub server_name: String,
    pub models: Vec<ModelSummary>,
    session: Option<ClientSession>,
    /// OpenModel sent, ModelInfo awaited.
    opening: Option<String>,
    models_opened: u32,
    /// `stats.updates` when the open model was asked for.
    updates_at_open: u64,
    next_view_seq: u32,
    /// Sent Views waiting for their Update: (seq, when sent).
    pending: Vec<(u32, Instant)>,
    pub stats: StreamStats,
    last_update: Option<Update>,
}

const STEP: Duration = Duration::from_secs(20);

/// A connect in progress: the link is opening with Hello queued; the server's Welcome
/// completes it. Dropping it cancels (the socket is abandoned or closed).
pub struct Connecting {
    link: Link,
}

/// Where a handshake stands after [`Connecting::poll`].
pub enum Handshake {
    Waiting(Connecting),
    /// Boxed: a client holds its session's decoder tables, kilobytes moved around otherwise.
    Done(Box<StreamClient>),
}

impl Connecting {
    pub fn link(&self) -> &Link {
        &self.link
    }

    /// Takes the next message if one is waiting (with `wait`, waits up to that long for it)
    /// and returns the client once it was Welcome. Never blocks with `wait: None`.
    pub fn poll(mut self, wait: Option<Duration>) -> Result<Handshake, StreamError> {
        let first = match wait {
            Some(wait) => self.link.recv_timeout(wait)?,
            None => self.link.try_recv()?,
        };
        match first {
            None => Ok(Handshake::Waiting(self)),
            Some(ServerMsg::Welcome {
                server_name,
                models,
                ..
            }) => Ok(Handshake::Done(Box::new(StreamClient {
                link: self.link,
                server_name,
                models,
                session: None,
                opening: None,
                models_opened: 0,
                updates_at_open: 0,
                next_view_seq: 1,
                pending: Vec::new(),
                stats: StreamStats::default(),
                last_update: None,
            }))),
            Some(ServerMsg::Error { code, message }) => Err(StreamError::Server { code, message }),
            Some(other) => Err(StreamError::Unexpected(format!("{other:?}"))),
        }
    }

    /// Waits for the handshake to complete, at most `timeout`.
    pub fn wait(mut self, timeout: Duration) -> Result<StreamClient, StreamError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(StreamError::Timeout("Welcome"));
            }
            match self.poll(Some(left))? {
                Handshake::Waiting(c) => self = c,
                Handshake::Done(client) => return Ok(*client),
            }
        }
    }
}

impl StreamClient {
    /// Starts connecting (TCP or WebSocket, by the URL) and returns at once with Hello queued.
    pub fn start(url: &str, client_name: &str) -> Result<Connecting, StreamError> {
        let mut link = Link::open(url)?;
        link.send(&ClientMsg::hello(client_name))?;
        Ok(Connecting { link })
    }

    /// Connects and completes the handshake (blocking; headless tools and tests).
    pub fn connect(url: &str, client_name: &str) -> Result<Self, StreamError> {
        Self::start(url, client_name)?.wait(STEP)
    }

    pub fn link(&self) -> &Link {
        &self.link
    }

    pub fn session(&self) -> Option<&ClientSession> {
        self.session.as_ref()
    }

    pub fn info(&self) -> Option<&ModelInfo> {
        self.session.as_ref().map(ClientSession::info)
    }

    /// How many models this connection has opened: a change tells a viewer to refit its
    /// camera and clear its node store, even when the same model was opened again.
    pub fn models_opened(&self) -> u32 {
        self.models_opened
    }

    /// The model being opened (OpenModel sent, ModelInfo not yet here).
    pub fn opening(&self) -> Option<&str> {
        self.opening.as_deref()
    }

    /// Asks for `name` and returns at once; ModelInfo and the first Update arrive through
    /// [`StreamClient::poll`]. Until ModelInfo, no model is open.
    pub fn request_open(&mut self, name: &str) -> Result<(), StreamError> {
        self.link
            .send(&ClientMsg::OpenModel { name: name.into() })?;
        self.session = None;
        self.opening = Some(name.into());
        self.pending.clear();
        self.last_update = None;
        self.updates_at_open = self.stats.updates;
        Ok(())
    }

    /// Opens `name`: ModelInfo, then the first Update (applied). Blocking.
    pub fn open(&mut self, name: &str) -> Result<&ModelInfo, StreamError> {
        self.request_open(name)?;
        let deadline = Instant::now() + STEP;
        while self.session.is_none() || self.stats.updates == self.updates_at_open {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(StreamError::Timeout("ModelInfo and the first Update"));
            }
            self.poll(Some(left))?;
        }
        self.session
            .as_ref()
            .map(ClientSession::info)
            .ok_or(StreamError::NoModel)
    }

    /// Statistical and differential models alike: the session decodes either kind (a
    /// differential model with unusable codec parameters fails on its first Update).
    fn accept_info(&mut self, info: ModelInfo) -> Result<(), StreamError> {
        self.session = Some(ClientSession::new(info));
        self.models_opened += 1;
        Ok(())
    }

    /// Reports the camera; the answer arrives through [`StreamClient::poll`].
    pub fn send_view(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> Result<u32, StreamError> {
        let seq = self.next_view_seq;
        self.next_view_seq = self.next_view_seq.wrapping_add(1);
        let view = View {
            seq,
            camera: *camera,
            viewport_px,
            mode,
            budget_bytes,
        };
        self.link.send(&ClientMsg::View(view))?;
        self.pending.push((seq, Instant::now()));
        Ok(seq)
    }

    /// Views sent and not yet answered.
    pub fn views_in_flight(&self) -> usize {
        self.pending.len()
    }

    fn handle(&mut self, msg: ServerMsg) -> Result<(), StreamError> {
        match msg {
            ServerMsg::ModelInfo(info) if self.opening.is_some() => {
                self.opening = None;
                self.accept_info(info)
            }
            // Answers a View of the model open before OpenModel: nothing left to apply it to.
            ServerMsg::Update(_) if self.session.is_none() && self.opening.is_some() => Ok(()),
            ServerMsg::Update(update) => {
                let session = self.session.as_mut().ok_or(StreamError::NoModel)?;
                let applied = session.apply(&update)?;
                self.stats.updates += 1;
                self.stats.splits += applied.splits as u64;
                self.stats.merges += applied.merges as u64;
                self.stats.payload_bytes += applied.payload_bytes as u64;
                // The server may coalesce Views: an Update answers its View and all before it.
                if let Some(pos) = self.pending.iter().position(|(s, _)| *s == update.view_seq) {
                    self.stats.last_latency_s = self.pending[pos].1.elapsed().as_secs_f64();
                    self.pending.drain(..=pos);
                }
                self.last_update = Some(update);
                Ok(())
            }
            ServerMsg::Error { code, message } => Err(StreamError::Server { code, message }),
            ServerMsg::Pong { .. } => Ok(()),
            ServerMsg::Bye => Err(StreamError::Link(LinkError::Closed)),
            other => Err(StreamError::Unexpected(format!("{other:?}"))),
        }
    }

    /// Applies every message waiting (or, with `wait`, waits up to that long for one first).
    /// Returns how many Updates were applied.
    pub fn poll(&mut self, wait: Option<Duration>) -> Result<u64, StreamError> {
        let before = self.stats.updates;
        if let Some(wait) = wait
            && let Some(msg) = self.link.recv_timeout(wait)?
        {
            self.handle(msg)?;
        }
        while let Some(msg) = self.link.try_recv()? {
            self.handle(msg)?;
        }
        Ok(self.stats.updates - before)
    }

    /// The last Update applied.
    pub fn last_update(&self) -> Option<&Update> {
        self.last_update.as_ref()
    }

    /// Sends Views for `camera` until an Update answering one is converged and has no ops.
    /// Returns the number of Views sent.
    pub fn converge(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        budget_bytes: Option<u32>,
        timeout: Duration,
    ) -> Result<u32, StreamError> {
        let deadline = Instant::now() + timeout;
        let mut views = 0;
        loop {
            let seq = self.send_view(camera, viewport_px, ViewMode::ViewDependent, budget_bytes)?;
            views += 1;
            while self.pending.iter().any(|(s, _)| *s == seq) {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Err(StreamError::Timeout("a converged Update"));
                }
                self.poll(Some(left.min(Duration::from_millis(200))))?;
            }
            if let Some(u) = &self.last_update
                && u.converged
                && u.ops.is_empty()
            {
                return Ok(views);
            }
        }
    }
}

/// What [`sync_store`] changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StoreSync {
    pub inserted: usize,
    pub removed: usize,
    /// Nodes the store refused (non-finite) or could not decode, with why.
    pub failed: Vec<(NodeId, String)>,
}

/// Makes `store` hold exactly the session's cut: decodes and inserts only nodes it does not
/// hold yet, frees the slots of nodes that left the cut.
pub fn sync_store(store: &mut NodeStore, session: &ClientSession) -> StoreSync {
    let mut report = StoreSync::default();
    if session.is_differential() {
        // DPs are drawn by the DP renderer (`sync_dps`); nothing of them goes here.
        store.clear();
        return report;
    }
    let stale: Vec<NodeId> = store
        .iter()
        .map(|(_, s)| s.id)
        .filter(|id| !session.is_in_cut(*id))
        .collect();
    for id in stale {
        store.remove(id);
        report.removed += 1;
    }
    let mut fresh: Vec<(NodeId, SpNode)> = Vec::new();
    for (id, record) in session.cut() {
        if store.slot_of(id).is_some() {
            continue;
        }
        match session.decoder().decode(record) {
            Ok(node) => fresh.push((id, node)),
            Err(e) => report.failed.push((id, e.to_string())),
        }
    }
    for (id, node) in fresh {
        match store.insert(id, &node) {
            Ok(_) => report.inserted += 1,
            Err(e) => report.failed.push((id, e.to_string())),
        }
    }
    report
}

/// Makes `store` hold exactly the session's cut of differential points (unchanged slots are
/// not re-uploaded by the renderer). Nothing for a statistical model.
pub fn sync_dps(
    store: &mut crate::render::dp::DpStore,
    session: &ClientSession,
) -> Result<(), crate::render::dp::DpStoreError> {
    if !session.is_differential() {
        store.clear();
        return Ok(());
    }
    let (dps, colors) = session.cut_dp_arrays();
    store.set_dps(&dps, colors.as_deref())
}

#[cfg(test)]
mod tests;
