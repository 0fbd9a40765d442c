//! The viewer's streaming client, independent of any UI: handshake (Hello → Welcome, OpenModel
//! → ModelInfo + first Update), camera reports as Views, Updates applied to the
//! [`ClientSession`] (which checks every op and the cut digest), and the node store of a
//! renderer kept equal to the session's cut, one delta at a time. [`StreamClient::converge`]
//! drives it for a fixed camera until the server reports convergence with no further ops.

use std::time::{Duration, Instant};

use cas_protocol::msg::{
    Camera, ClientMsg, ErrorCode, ModelInfo, ModelSummary, PROTOCOL_VERSION, ServerMsg, Update,
    View, ViewMode,
};
use cas_protocol::quant::ModelKind;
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
    #[error("model {0:?} holds differential points; this viewer draws statistical points")]
    WrongKind(String),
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
    next_view_seq: u32,
    /// Sent Views waiting for their Update: (seq, when sent).
    pending: Vec<(u32, Instant)>,
    pub stats: StreamStats,
    last_update: Option<Update>,
}

const STEP: Duration = Duration::from_secs(20);

impl StreamClient {
    /// Connects and completes the handshake.
    pub fn connect(url: &str, client_name: &str) -> Result<Self, StreamError> {
        let mut link = Link::connect(url, Duration::from_secs(10))?;
        link.send(&ClientMsg::Hello {
            version: PROTOCOL_VERSION,
            client_name: client_name.into(),
        })?;
        match link.recv_timeout(STEP)? {
            Some(ServerMsg::Welcome {
                server_name,
                models,
                ..
            }) => Ok(StreamClient {
                link,
                server_name,
                models,
                session: None,
                next_view_seq: 1,
                pending: Vec::new(),
                stats: StreamStats::default(),
                last_update: None,
            }),
            Some(ServerMsg::Error { code, message }) => Err(StreamError::Server { code, message }),
            Some(other) => Err(StreamError::Unexpected(format!("{other:?}"))),
            None => Err(StreamError::Timeout("Welcome")),
        }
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

    /// Opens `name`: ModelInfo, then the first Update (applied).
    pub fn open(&mut self, name: &str) -> Result<&ModelInfo, StreamError> {
        self.link
            .send(&ClientMsg::OpenModel { name: name.into() })?;
        self.session = None;
        let deadline = Instant::now() + STEP;
        while self.session.is_none() || self.stats.updates == 0 {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.link.recv_timeout(left)? {
                Some(ServerMsg::ModelInfo(info)) => {
                    if info.codec.kind != ModelKind::Statistical {
                        return Err(StreamError::WrongKind(info.name));
                    }
                    self.session = Some(ClientSession::new(info));
                }
                Some(msg) => self.handle(msg)?,
                None => return Err(StreamError::Timeout("ModelInfo and the first Update")),
            }
        }
        self.session
            .as_ref()
            .map(ClientSession::info)
            .ok_or(StreamError::NoModel)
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

#[cfg(test)]
mod tests;
