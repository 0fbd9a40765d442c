//! The streaming server's network side (thesis §5.2.1, issue "Transports and process"): a raw
//! TCP listener with length-prefixed frames and an HTTP listener that upgrades `/ws` to
//! WebSocket, serves `/healthz`, `/metrics` and the web client's static files. Both run the same
//! session logic over a small [`transport`] seam; limits, metrics and graceful shutdown live
//! beside them. Models are loaded once and shared by every session through `Arc`s.

mod handshake;
mod http;
mod limits;
mod metrics;
mod session;
pub mod shutdown;
pub mod tcp;
pub mod tls;
pub mod token;
mod transport;
mod ws;

use std::collections::{BTreeMap, HashMap};
use std::net::IpAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use cas_protocol::msg::{ModelInfo, ModelSummary};
use thiserror::Error;
use tokio::net::TcpListener;
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};

pub use limits::{Limits, TokenBucket};
pub use metrics::{LATENCY_BUCKETS_S, Metrics};
pub use transport::{RecvError, SendError};

use crate::archive::{Archive, ArchiveError};
use crate::cut::{ModelError, ServedModel};

/// One servable model: the shared cut-mirror model plus the messages that describe it.
#[derive(Debug)]
pub struct ModelEntry {
    pub served: Arc<ServedModel>,
    pub info: ModelInfo,
    pub summary: ModelSummary,
    /// Shadow computations for the lights sessions ask for (built on first use).
    pub shadows: crate::shadow::service::ModelShadows,
}

impl ModelEntry {
    pub fn new(served: ServedModel) -> Self {
        Self::shared(Arc::new(served))
    }

    /// An entry for a model already shared (say, by a server started again on it).
    pub fn shared(served: Arc<ServedModel>) -> Self {
        let info = served.info();
        let summary = served.summary();
        Self {
            shadows: crate::shadow::service::ModelShadows::new(Arc::clone(&served)),
            served,
            info,
            summary,
        }
    }

    /// Opens the archive at `path` and names the model after the file stem.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .filter(|s| !s.is_empty())
            .ok_or_else(|| LoadError::BadName(path.to_path_buf()))?
            .to_owned();
        let archive = Archive::open(path)?;
        if let Some(unified) = archive.unified() {
            // Approximate until the wire carries the correlations: clients get the separate
            // Gaussians of every node.
            tracing::info!(
                model = name,
                unified_nodes = unified.len(),
                "unified nodes are streamed as separate Gaussians"
            );
        }
        let served =
            ServedModel::from_archive(&name, &archive).map_err(|error| LoadError::Model {
                path: path.to_path_buf(),
                error,
            })?;
        Ok(Self::new(served))
    }
}

/// Why the server cannot start with the given models.
#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{0}: cannot name a model after this file")]
    BadName(PathBuf),
    /// The archive's errors name its path already.
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error("{path}: {error}")]
    Model { path: PathBuf, error: ModelError },
    #[error("two models are named {0:?}")]
    DuplicateName(String),
    #[error("no models to serve")]
    NoModels,
}

/// Everything sessions share: models, limits, metrics, the admission counter.
#[derive(Debug)]
pub struct ServerState {
    pub server_name: String,
    pub limits: Limits,
    pub metrics: Metrics,
    /// Served at `/` when set; otherwise a placeholder page.
    pub static_dir: Option<PathBuf>,
    /// Send packed Updates to clients that ask for them (on unless `serve --plain-updates`).
    pub packed_updates: bool,
    /// TLS on both listeners (`serve --tls-cert --tls-key`); plain when `None`.
    pub tls: Option<Arc<tls::TlsSource>>,
    /// Access tokens are required when set (`serve --token-key`).
    pub tokens: Option<token::TokenKey>,
    /// Origins whose pages may open the WebSocket (`serve --allow-origin`); any when empty.
    /// Requests without an Origin header (non-browser clients) are not affected.
    pub allowed_origins: Vec<String>,
    models: BTreeMap<String, Arc<ModelEntry>>,
    admission: Arc<Semaphore>,
    max_clients: u32,
    /// Refinements of large models running at once on the blocking pool: one per core.
    pub(crate) refine_slots: Arc<Semaphore>,
    /// Connections in their handshake, per peer address (`Limits::handshakes_per_ip`).
    handshakes: PerAddress,
    /// Greeted sessions per peer address (`Limits::sessions_per_ip`).
    sessions: PerAddress,
}

/// Counts of something per peer address (connections in their handshake, sessions), each
/// bounded by a limit; a place is an [`AddressSlot`], given back when dropped.
#[derive(Debug, Default)]
pub(crate) struct PerAddress(Arc<std::sync::Mutex<HashMap<IpAddr, usize>>>);

impl PerAddress {
    /// A place for `ip`, or `None` when it already holds `limit`.
    fn take(&self, ip: IpAddr, limit: usize) -> Option<AddressSlot> {
        // A poisoned map only means a panic elsewhere while counting; count on regardless.
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let n = map.entry(ip).or_insert(0);
        if *n >= limit {
            return None;
        }
        *n += 1;
        Some(AddressSlot {
            ip,
            counts: Arc::clone(&self.0),
        })
    }

    fn total(&self) -> usize {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .sum()
    }
}

/// One place under a [`PerAddress`] limit; given back when dropped.
#[derive(Debug)]
pub(crate) struct AddressSlot {
    ip: IpAddr,
    counts: Arc<std::sync::Mutex<HashMap<IpAddr, usize>>>,
}

/// A connection's place among its address's handshakes.
pub(crate) type HandshakeSlot = AddressSlot;

impl Drop for AddressSlot {
    fn drop(&mut self) {
        let mut map = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = map.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                map.remove(&self.ip);
            }
        }
    }
}

impl ServerState {
    pub fn new(
        server_name: impl Into<String>,
        models: Vec<ModelEntry>,
        limits: Limits,
        static_dir: Option<PathBuf>,
    ) -> Result<Self, LoadError> {
        if models.is_empty() {
            return Err(LoadError::NoModels);
        }
        let mut by_name = BTreeMap::new();
        for entry in models {
            let name = entry.info.name.clone();
            if by_name.insert(name.clone(), Arc::new(entry)).is_some() {
                return Err(LoadError::DuplicateName(name));
            }
        }
        let max_clients =
            u32::try_from(limits.max_clients.min(Semaphore::MAX_PERMITS)).unwrap_or(u32::MAX);
        Ok(Self {
            server_name: server_name.into(),
            admission: Arc::new(Semaphore::new(max_clients as usize)),
            refine_slots: Arc::new(Semaphore::new(
                std::thread::available_parallelism().map_or(2, std::num::NonZero::get),
            )),
            max_clients,
            limits,
            metrics: Metrics::default(),
            static_dir,
            packed_updates: true,
            tls: None,
            tokens: None,
            allowed_origins: Vec::new(),
            models: by_name,
            handshakes: PerAddress::default(),
            sessions: PerAddress::default(),
        })
    }

    /// A handshake place for a connection from `ip`, or `None` when that address already has
    /// `Limits::handshakes_per_ip` connections in their handshake.
    pub(crate) fn begin_handshake(&self, ip: IpAddr) -> Option<HandshakeSlot> {
        self.handshakes.take(ip, self.limits.handshakes_per_ip)
    }

    /// Connections in their handshake now, over all addresses.
    pub fn handshakes_in_progress(&self) -> usize {
        self.handshakes.total()
    }

    /// A session place for `ip`, or `None` when that address already has
    /// `Limits::sessions_per_ip` sessions.
    pub(crate) fn begin_session(&self, ip: IpAddr) -> Option<AddressSlot> {
        self.sessions.take(ip, self.limits.sessions_per_ip)
    }

    /// Models in name order.
    pub fn models(&self) -> impl Iterator<Item = &Arc<ModelEntry>> {
        self.models.values()
    }

    pub fn model(&self, name: &str) -> Option<Arc<ModelEntry>> {
        self.models.get(name).cloned()
    }

    /// A session slot, or `None` at the client limit.
    fn try_admit(&self) -> Option<OwnedSemaphorePermit> {
        Arc::clone(&self.admission).try_acquire_owned().ok()
    }
}

/// Resolves once shutdown has been signalled (or its sender is gone). Holds no guard across
/// the await, so session futures stay `Send`.
async fn stopped(shutdown: &mut watch::Receiver<bool>) {
    let _ = shutdown.wait_for(|stop| *stop).await;
}

/// The sockets to serve on; any may be absent.
#[derive(Debug, Default)]
pub struct Listeners {
    pub tcp: Option<TcpListener>,
    pub http: Option<TcpListener>,
    /// `/metrics` and `/healthz` alone, plain HTTP (`serve --metrics-http`, an address for the
    /// scraper only); when given, the main HTTP port no longer answers `/metrics`.
    pub metrics: Option<TcpListener>,
}

/// Serves until `shutdown` resolves, then stops accepting, sends every session Bye and waits
/// up to `Limits::shutdown_grace` for them to finish.
pub async fn run(
    listeners: Listeners,
    state: Arc<ServerState>,
    shutdown: impl Future<Output = ()>,
) {
    let (stop_tx, stop_rx) = watch::channel(false);
    let tcp_task = listeners
        .tcp
        .map(|l| tokio::spawn(tcp::accept_loop(l, Arc::clone(&state), stop_rx.clone())));
    let private_metrics = listeners.metrics.is_some();
    let http_task = listeners.http.map(|l| {
        let app = http::router(Arc::clone(&state), stop_rx.clone(), !private_metrics);
        tokio::spawn(http::serve(
            l,
            app,
            Arc::clone(&state),
            stop_rx.clone(),
            true,
        ))
    });
    let metrics_task = listeners.metrics.map(|l| {
        let app = http::metrics_router(Arc::clone(&state), stop_rx.clone());
        tokio::spawn(http::serve(
            l,
            app,
            Arc::clone(&state),
            stop_rx.clone(),
            false,
        ))
    });
    shutdown.await;
    tracing::info!("shutting down: no new clients, telling sessions to close");
    let _ = stop_tx.send(true);
    let grace = state.limits.shutdown_grace;
    let deadline = tokio::time::Instant::now() + grace;
    if let Some(task) = tcp_task {
        let _ = tokio::time::timeout_at(deadline, task).await;
    }
    // Every session holds a permit until it ends, so all permits back = all sessions done.
    let drained =
        tokio::time::timeout_at(deadline, state.admission.acquire_many(state.max_clients));
    if drained.await.is_err() {
        tracing::warn!(
            "{} sessions still open after {grace:?}",
            state.metrics.sessions()
        );
    }
    for mut task in http_task.into_iter().chain(metrics_task) {
        if tokio::time::timeout_at(deadline, &mut task).await.is_err() {
            tracing::debug!("http listener did not drain in time");
            task.abort();
        }
    }
    tracing::info!("server stopped");
}
