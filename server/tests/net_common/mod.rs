//! Shared harness of the network tests: a real archive built once from the bunny mesh (or the
//! synthetic plane when the data is absent), an in-process server on loopback port 0, raw TCP
//! and WebSocket test clients, a client-side cut tracker that checks every Update's length and
//! digest, and a "healthy" client that keeps refining while a test abuses the server.
#![allow(dead_code, unused_imports)] // each test binary uses a part

mod client;
mod healthy;

pub use client::{Client, Kind};
pub use healthy::{CutTracker, HealthyPair, orbit_view};

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tokio::time::timeout;

/// Bound on any single wait in these tests.
pub const STEP: Duration = Duration::from_secs(10);

/// Name the tests open.
pub const MODEL: &str = "bunny";

#[path = "../bunny_source/mod.rs"]
mod bunny_source;
use bunny_source::bunny_obj as bunny_source;

fn build_options() -> BuildOptions {
    BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    }
}

/// The bunny archive, built once per test binary into a temporary directory.
fn bunny_archive() -> Option<&'static Path> {
    static ARCHIVE: OnceLock<Option<(tempfile::TempDir, PathBuf)>> = OnceLock::new();
    ARCHIVE
        .get_or_init(|| {
            let Some(source) = bunny_source() else {
                println!("bunny.obj not found; network tests use the synthetic plane model");
                return None;
            };
            let dir = tempfile::tempdir().expect("tempdir");
            let path = dir.path().join(format!("{MODEL}.cas"));
            build_archive(&[source], &build_options(), &path, &NoProgress)
                .expect("building the bunny archive");
            Some((dir, path))
        })
        .as_ref()
        .map(|(_, p)| p.as_path())
}

/// A fresh entry for the test model (archives are cheap to open; the build is shared).
pub fn model_entry() -> ModelEntry {
    match bunny_archive() {
        Some(path) => ModelEntry::load(path).expect("loading the bunny archive"),
        None => ModelEntry::new(
            cas_server::cut::synthetic::plane_model(MODEL, 12, 8).expect("plane model"),
        ),
    }
}

/// Limits for tests: generous rates so healthy clients are never throttled.
pub fn test_limits() -> Limits {
    Limits {
        views_per_sec: 10_000.0,
        view_burst: 100.0,
        messages_per_sec: 10_000.0,
        message_burst: 10_000.0,
        shutdown_grace: Duration::from_secs(2),
        ..Limits::default()
    }
}

/// A server on loopback port 0, both transports.
pub struct TestServer {
    pub tcp: SocketAddr,
    pub http: SocketAddr,
    pub state: Arc<ServerState>,
    stop: Option<oneshot::Sender<()>>,
    task: JoinHandle<()>,
}

impl TestServer {
    pub async fn start(limits: Limits) -> Self {
        Self::start_with(limits, None).await
    }

    pub async fn start_with(limits: Limits, static_dir: Option<PathBuf>) -> Self {
        Self::start_models(limits, static_dir, vec![model_entry()]).await
    }

    pub async fn start_models(
        limits: Limits,
        static_dir: Option<PathBuf>,
        models: Vec<ModelEntry>,
    ) -> Self {
        let state =
            Arc::new(ServerState::new("test-server", models, limits, static_dir).expect("state"));
        let tcp = TcpListener::bind("127.0.0.1:0").await.expect("bind tcp");
        let http = TcpListener::bind("127.0.0.1:0").await.expect("bind http");
        let (tcp_addr, http_addr) = (
            tcp.local_addr().expect("addr"),
            http.local_addr().expect("addr"),
        );
        let (stop, stopped) = oneshot::channel::<()>();
        let listeners = Listeners {
            tcp: Some(tcp),
            http: Some(http),
            ..Listeners::default()
        };
        let task = tokio::spawn(net::run(listeners, Arc::clone(&state), async move {
            let _ = stopped.await;
        }));
        Self {
            tcp: tcp_addr,
            http: http_addr,
            state,
            stop: Some(stop),
            task,
        }
    }

    /// Triggers shutdown and waits for `run` to return.
    pub async fn shutdown(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        timeout(STEP, &mut self.task)
            .await
            .expect("run returned in time")
            .expect("run task");
    }

    /// Waits until the sessions gauge reads `n`.
    pub async fn wait_sessions(&self, n: i64) {
        let waited = timeout(STEP, async {
            while self.state.metrics.sessions() != n {
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        });
        assert!(
            waited.await.is_ok(),
            "sessions {} != {n}",
            self.state.metrics.sessions()
        );
    }
}
