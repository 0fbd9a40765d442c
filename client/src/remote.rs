//! One streaming session with a remote server, async (the shape of mini-redis' client): connect,
//! Hello → Welcome, OpenModel → ModelInfo + the initial Update, then one View per frame
//! answered by Updates that the [`ClientSession`] applies and checks against the server's cut
//! digest. A lost link (closed socket, Bye, a server restart) is answered by reconnecting with
//! back-off and sending Resume — the cut by id — so the server rebuilds its mirror from what
//! the client holds and sends none of it again; only if the server no longer knows that cut
//! (another build of the model) does the session open the model afresh, and the node payload
//! it then receives again is counted in [`RemoteSession::resent_payload_bytes`]. The headless
//! tools (`probe`, `load`) drive it; the browser's tick-driven client follows the same rules.

use std::collections::HashSet;
use std::time::{Duration, Instant};

use cas_protocol::NodeId;
use cas_protocol::msg::{
    Camera, ClientMsg, DeltaOp, ErrorCode, ModelInfo, ServerMsg, Update, View, ViewMode,
};
use thiserror::Error;

use crate::camera_path::ModelFrame;
use crate::connection::{ConnError, Connection};
use crate::session::{ClientSession, SessionError};

/// Why a session step failed.
#[derive(Debug, Error)]
pub enum RemoteError {
    #[error("connection to {url}: {source}")]
    Conn {
        url: String,
        #[source]
        source: ConnError,
    },
    #[error("server error {}: {message}", code.as_str())]
    Server { code: ErrorCode, message: String },
    #[error("the server said Bye")]
    Bye,
    #[error("expected {expected}, got {got}")]
    Unexpected { expected: &'static str, got: String },
    #[error("update {seq} (view {view_seq}) does not match the server's cut: {source}")]
    Session {
        seq: u64,
        view_seq: u32,
        #[source]
        source: SessionError,
    },
    #[error("the link stayed down after {attempts} attempts to resume; last: {last}")]
    GaveUp {
        attempts: u32,
        last: Box<RemoteError>,
    },
}

impl RemoteError {
    /// A failure that a new connection may cure (as opposed to a refusal or a bad server).
    pub fn is_link_lost(&self) -> bool {
        match self {
            RemoteError::Conn { source, .. } => matches!(
                source,
                ConnError::Io(_)
                    | ConnError::Closed
                    | ConnError::WebSocket(_)
                    | ConnError::NoHeader
            ),
            RemoteError::Bye => true,
            RemoteError::Server { code, .. } => matches!(
                code,
                ErrorCode::TooManyClients | ErrorCode::Internal | ErrorCode::MemoryLimit
            ),
            _ => false,
        }
    }
}

/// What one frame cost and produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameStats {
    /// Socket bytes received for this frame (framing included; a resume's handshake too).
    pub bytes_in: u64,
    pub payload_bytes: usize,
    pub ops: usize,
    pub splits: usize,
    pub merges: usize,
    pub converged: bool,
    /// View sent → its Update received.
    pub update_ms: f64,
    pub apply_ms: f64,
    pub nodes_in_cut: usize,
    /// Reconnections this frame needed (0 normally).
    pub resumes: u32,
}

/// How a lost link is retried: `attempts` connections, waiting `first_delay`, then twice as
/// long each time up to `max_delay`.
#[derive(Clone, Copy, Debug)]
pub struct Retry {
    pub attempts: u32,
    pub first_delay: Duration,
    pub max_delay: Duration,
}

impl Default for Retry {
    fn default() -> Self {
        Self {
            attempts: 8,
            first_delay: Duration::from_millis(250),
            max_delay: Duration::from_secs(8),
        }
    }
}

/// A connected session with one model open.
pub struct RemoteSession {
    url: String,
    client_name: String,
    model: String,
    conn: Connection,
    pub session: ClientSession,
    pub frame: ModelFrame,
    /// Socket bytes of the startup phase (handshake, ModelInfo, initial Update).
    pub startup_bytes_in: u64,
    pub startup_ms: f64,
    /// Sessions continued with Resume after a lost link.
    pub resumes: u32,
    /// Node payload received again for nodes this client held when its link was lost (only a
    /// fresh reopen after a refused Resume sends any).
    pub resent_payload_bytes: u64,
    /// Nodes held before a fresh reopen; their payload counts as resent.
    held_before_reopen: HashSet<NodeId>,
    /// Socket bytes of connections already closed.
    closed_bytes_in: u64,
    closed_bytes_out: u64,
    seq: u32,
}

impl RemoteSession {
    /// Connects, opens `model` and applies its initial Update.
    pub async fn open(url: &str, model: &str, client_name: &str) -> Result<Self, RemoteError> {
        let started = Instant::now();
        let mut conn = connect(url, client_name).await?;
        send(&mut conn, url, &ClientMsg::OpenModel { name: model.into() }).await?;
        let info = expect_info(&mut conn, url).await?;
        let frame = ModelFrame::of(&info);
        let mut session = ClientSession::new(info);
        let first = expect_update(&mut conn, url).await?;
        apply(&mut session, &first)?;
        Ok(RemoteSession {
            url: url.to_owned(),
            client_name: client_name.to_owned(),
            model: model.to_owned(),
            startup_bytes_in: conn.bytes_in(),
            startup_ms: started.elapsed().as_secs_f64() * 1e3,
            conn,
            session,
            frame,
            resumes: 0,
            resent_payload_bytes: 0,
            held_before_reopen: HashSet::new(),
            closed_bytes_in: 0,
            closed_bytes_out: 0,
            seq: 0,
        })
    }

    /// Sends one View and applies Updates until the one answering it has arrived.
    pub async fn step(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> Result<FrameStats, RemoteError> {
        self.seq = self.seq.wrapping_add(1);
        let before = self.bytes_in();
        let sent = Instant::now();
        let view = View {
            seq: self.seq,
            camera,
            viewport_px,
            mode,
            budget_bytes,
        };
        send(&mut self.conn, &self.url, &ClientMsg::View(view)).await?;
        let mut stats = FrameStats::default();
        loop {
            let update = expect_update(&mut self.conn, &self.url).await?;
            let received = Instant::now();
            self.count_resent(&update);
            let applied = apply(&mut self.session, &update)?;
            stats.apply_ms += received.elapsed().as_secs_f64() * 1e3;
            stats.ops += applied.ops;
            stats.splits += applied.splits;
            stats.merges += applied.merges;
            stats.payload_bytes += applied.payload_bytes;
            if update.view_seq == self.seq {
                stats.update_ms = (received - sent).as_secs_f64() * 1e3;
                stats.converged = update.converged;
                break;
            }
        }
        stats.bytes_in = self.bytes_in() - before;
        stats.nodes_in_cut = self.session.cut_len();
        Ok(stats)
    }

    /// [`Self::step`], resuming (with `retry`'s back-off) and stepping again whenever the link
    /// is lost; any other failure is returned at once.
    pub async fn step_resuming(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
        retry: &Retry,
    ) -> Result<FrameStats, RemoteError> {
        let before = self.bytes_in();
        let mut resumes = 0;
        loop {
            match self.step(camera, viewport_px, mode, budget_bytes).await {
                Ok(mut stats) => {
                    stats.resumes = resumes;
                    stats.bytes_in = self.bytes_in() - before;
                    return Ok(stats);
                }
                Err(e) if e.is_link_lost() => {
                    tracing::info!(url = %self.url, "link lost ({e}); resuming");
                    self.resume_with(retry, e).await?;
                    resumes += 1;
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Reconnects with back-off until a Resume (or, refused, a fresh open) succeeds.
    async fn resume_with(&mut self, retry: &Retry, lost: RemoteError) -> Result<(), RemoteError> {
        let mut delay = retry.first_delay;
        let mut last = lost;
        for _ in 0..retry.attempts {
            tokio::time::sleep(delay).await;
            delay = (delay * 2).min(retry.max_delay);
            match self.resume().await {
                Ok(()) => return Ok(()),
                Err(e) if e.is_link_lost() => last = e,
                Err(e) => return Err(e),
            }
        }
        Err(RemoteError::GaveUp {
            attempts: retry.attempts,
            last: Box::new(last),
        })
    }

    /// One reconnection: Hello, then Resume with the held cut. The server answers with the
    /// model's ModelInfo and an Update that takes the cut where it refines it (no payload
    /// for anything held). A model that changed under its name, or a refused Resume, opens
    /// the model afresh.
    pub async fn resume(&mut self) -> Result<(), RemoteError> {
        let mut conn = connect(&self.url, &self.client_name).await?;
        send(&mut conn, &self.url, &self.session.resume_request()).await?;
        let open = ClientMsg::OpenModel {
            name: self.model.clone(),
        };
        match recv(&mut conn, &self.url).await {
            Ok(ServerMsg::ModelInfo(info)) if &info == self.session.info() => {
                let first = expect_update(&mut conn, &self.url).await?;
                apply(&mut self.session, &first)?;
            }
            Ok(ServerMsg::ModelInfo(_)) => {
                tracing::info!(url = %self.url, "the model changed under its name; opening afresh");
                send(&mut conn, &self.url, &open).await?;
                // The answer to the Resume, for a cut of the old tree.
                expect_update(&mut conn, &self.url).await?;
                self.reopen(&mut conn).await?;
            }
            Err(RemoteError::Server {
                code: ErrorCode::BadResume,
                message,
            }) => {
                tracing::info!(url = %self.url, "resume refused ({message}); opening afresh");
                send(&mut conn, &self.url, &open).await?;
                self.reopen(&mut conn).await?;
            }
            Ok(other) => return Err(unexpected("ModelInfo", &other)),
            Err(e) => return Err(e),
        }
        let old = std::mem::replace(&mut self.conn, conn);
        self.closed_bytes_in += old.bytes_in();
        self.closed_bytes_out += old.bytes_out();
        self.resumes += 1;
        Ok(())
    }

    /// The answer to an OpenModel after a lost session: a new session from its ModelInfo and
    /// initial Update; whatever was held before and comes again counts as resent.
    async fn reopen(&mut self, conn: &mut Connection) -> Result<(), RemoteError> {
        let info = expect_info(conn, &self.url).await?;
        self.held_before_reopen = held_ids(&self.session);
        self.frame = ModelFrame::of(&info);
        self.session = ClientSession::new(info);
        let first = expect_update(conn, &self.url).await?;
        self.count_resent(&first);
        apply(&mut self.session, &first)?;
        Ok(())
    }

    /// Adds the payload of nodes held before a fresh reopen to the resent count.
    fn count_resent(&mut self, update: &Update) {
        if self.held_before_reopen.is_empty() {
            return;
        }
        for op in &update.ops {
            match op {
                DeltaOp::Root { record } if self.held_before_reopen.contains(&NodeId::ROOT) => {
                    self.resent_payload_bytes += record.len() as u64;
                }
                DeltaOp::Split { node, children } => {
                    let held = node
                        .children()
                        .is_some_and(|c| c.iter().all(|c| self.held_before_reopen.contains(c)));
                    if held {
                        self.resent_payload_bytes += children.len() as u64;
                    }
                }
                _ => {}
            }
        }
    }

    /// Socket bytes received over every connection of this session.
    pub fn bytes_in(&self) -> u64 {
        self.closed_bytes_in + self.conn.bytes_in()
    }

    /// Socket bytes sent over every connection of this session.
    pub fn bytes_out(&self) -> u64 {
        self.closed_bytes_out + self.conn.bytes_out()
    }

    pub fn model_info(&self) -> &ModelInfo {
        self.session.info()
    }

    /// Says Bye and closes the transport.
    pub async fn close(mut self) {
        let _ = self.conn.send(&ClientMsg::Bye).await;
        self.conn.close().await;
    }
}

/// The cut and every ancestor of it: what the client holds.
fn held_ids(session: &ClientSession) -> HashSet<NodeId> {
    let mut held = HashSet::new();
    for (id, _) in session.cut() {
        let mut node = Some(id);
        while let Some(n) = node {
            if !held.insert(n) {
                break;
            }
            node = n.parent();
        }
    }
    held
}

fn conn_error(url: &str) -> impl FnOnce(ConnError) -> RemoteError + '_ {
    move |source| RemoteError::Conn {
        url: url.to_owned(),
        source,
    }
}

/// Connects and completes Hello → Welcome.
async fn connect(url: &str, client_name: &str) -> Result<Connection, RemoteError> {
    let mut conn = Connection::connect(url).await.map_err(conn_error(url))?;
    send(&mut conn, url, &ClientMsg::hello(client_name)).await?;
    match recv(&mut conn, url).await? {
        ServerMsg::Welcome { .. } => Ok(conn),
        other => Err(unexpected("Welcome", &other)),
    }
}

async fn send(conn: &mut Connection, url: &str, msg: &ClientMsg) -> Result<(), RemoteError> {
    conn.send(msg).await.map_err(conn_error(url))
}

/// The next message; an Error or Bye from the server becomes the error it is.
async fn recv(conn: &mut Connection, url: &str) -> Result<ServerMsg, RemoteError> {
    match conn.recv().await.map_err(conn_error(url))? {
        ServerMsg::Error { code, message } => Err(RemoteError::Server { code, message }),
        ServerMsg::Bye => Err(RemoteError::Bye),
        msg => Ok(msg),
    }
}

async fn expect_info(conn: &mut Connection, url: &str) -> Result<ModelInfo, RemoteError> {
    match recv(conn, url).await? {
        ServerMsg::ModelInfo(info) => Ok(info),
        other => Err(unexpected("ModelInfo", &other)),
    }
}

/// The next Update; Pongs are skipped.
async fn expect_update(conn: &mut Connection, url: &str) -> Result<Update, RemoteError> {
    loop {
        match recv(conn, url).await? {
            ServerMsg::Update(update) => return Ok(update),
            ServerMsg::Pong { .. } => {}
            other => return Err(unexpected("an Update", &other)),
        }
    }
}

fn apply(
    session: &mut ClientSession,
    update: &Update,
) -> Result<crate::session::ApplyStats, RemoteError> {
    session
        .apply(update)
        .map_err(|source| RemoteError::Session {
            seq: update.seq,
            view_seq: update.view_seq,
            source,
        })
}

/// A message's kind, never its contents (a ModelInfo carries kilobytes of codebooks).
fn unexpected(expected: &'static str, got: &ServerMsg) -> RemoteError {
    let got = match got {
        ServerMsg::Error { code, message } => format!("error {}: {message}", code.as_str()),
        ServerMsg::Welcome { .. } => "Welcome".into(),
        ServerMsg::ModelInfo(_) => "ModelInfo".into(),
        ServerMsg::Update(_) => "Update".into(),
        ServerMsg::Pong { .. } => "Pong".into(),
        ServerMsg::Bye => "Bye".into(),
    };
    RemoteError::Unexpected { expected, got }
}
