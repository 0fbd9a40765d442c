//! Shared harness of the network tests: a real archive built once from the bunny mesh (or the
//! synthetic plane when the data is absent), an in-process server on loopback port 0, raw TCP
//! and WebSocket test clients, a client-side cut tracker that checks every Update's length and
//! digest, and a "healthy" client that keeps refining while a test abuses the server.
#![allow(dead_code)]

use std::collections::HashSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use cas_protocol::NodeId;
use cas_protocol::frame;
use cas_protocol::msg::{
    Camera, ClientMsg, DeltaOp, ModelInfo, PROTOCOL_VERSION, ServerMsg, Update, View, ViewMode,
    cut_digest, decode_server, encode_client,
};
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{oneshot, watch};
use tokio::task::JoinHandle;
use tokio::time::timeout;
use tokio_tungstenite::tungstenite::Message;

/// Bound on any single wait in these tests.
pub const STEP: Duration = Duration::from_secs(10);

/// Name the tests open.
pub const MODEL: &str = "bunny";

fn bunny_source() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    [
        root.join("../data/bunny.obj"),
        root.join("../../shared/data/meshes/bunny.obj"),
    ]
    .into_iter()
    .find(|p| p.exists())
}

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
        let state = Arc::new(
            ServerState::new("test-server", vec![model_entry()], limits, static_dir)
                .expect("state"),
        );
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

/// A test client over either transport; raw access for fault injection.
pub enum Client {
    Tcp { stream: TcpStream, buf: Vec<u8> },
    Ws(Box<tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<TcpStream>>>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Tcp,
    Ws,
}

impl Client {
    pub async fn connect(server: &TestServer, kind: Kind) -> Self {
        match kind {
            Kind::Tcp => Self::tcp(server.tcp).await,
            Kind::Ws => Self::ws(server.http).await,
        }
    }

    pub async fn tcp(addr: SocketAddr) -> Self {
        let stream = timeout(STEP, TcpStream::connect(addr))
            .await
            .expect("connect")
            .expect("tcp");
        Client::Tcp {
            stream,
            buf: Vec::new(),
        }
    }

    pub async fn ws(addr: SocketAddr) -> Self {
        let url = format!("ws://{addr}/ws");
        let (socket, _) = timeout(STEP, tokio_tungstenite::connect_async(url))
            .await
            .expect("ws connect in time")
            .expect("ws connect");
        Client::Ws(Box::new(socket))
    }

    pub async fn send(&mut self, msg: &ClientMsg) {
        let payload = encode_client(msg).expect("encode");
        match self {
            Client::Tcp { .. } => {
                let mut framed = Vec::new();
                frame::write_frame(&payload, &mut framed).expect("frame");
                self.send_raw(&framed).await;
            }
            Client::Ws(_) => self.send_raw(&payload).await,
        }
    }

    /// Bytes as they are: TCP bytes on the stream, or one binary WebSocket message.
    pub async fn send_raw(&mut self, bytes: &[u8]) {
        let sent = match self {
            Client::Tcp { stream, .. } => stream.write_all(bytes).await.is_ok(),
            Client::Ws(ws) => ws
                .send(Message::Binary(bytes.to_vec().into()))
                .await
                .is_ok(),
        };
        // A server that already closed is fine here; the caller checks what it answered.
        let _ = sent;
    }

    /// The next message; `None` once the server closed (or reset) the connection.
    pub async fn recv(&mut self) -> Option<ServerMsg> {
        timeout(STEP, self.recv_inner())
            .await
            .expect("server answered in time")
    }

    async fn recv_inner(&mut self) -> Option<ServerMsg> {
        match self {
            Client::Tcp { stream, buf } => loop {
                match frame::parse(buf) {
                    Ok((payload, used)) => {
                        let msg = decode_server(payload).expect("server sent a valid message");
                        buf.drain(..used);
                        return Some(msg);
                    }
                    Err(frame::FrameError::Incomplete) => {}
                    Err(e) => panic!("server sent an invalid frame: {e}"),
                }
                match stream.read_buf(buf).await {
                    Ok(0) | Err(_) => return None,
                    Ok(_) => {}
                }
            },
            Client::Ws(ws) => loop {
                match ws.next().await {
                    Some(Ok(Message::Binary(bytes))) => {
                        return Some(decode_server(&bytes).expect("server sent a valid message"));
                    }
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                    Some(Ok(_)) => {}
                }
            },
        }
    }

    /// Asserts the server closes the connection, skipping anything sent before.
    pub async fn expect_closed(&mut self) {
        while let Some(msg) = self.recv().await {
            assert!(
                matches!(msg, ServerMsg::Error { .. } | ServerMsg::Bye),
                "unexpected {msg:?}"
            );
        }
    }

    pub async fn hello(&mut self) -> Vec<cas_protocol::msg::ModelSummary> {
        self.send(&ClientMsg::Hello {
            version: PROTOCOL_VERSION,
            client_name: "test".into(),
        })
        .await;
        match self.recv().await {
            Some(ServerMsg::Welcome {
                version, models, ..
            }) => {
                assert_eq!(version, PROTOCOL_VERSION);
                models
            }
            other => panic!("expected Welcome, got {other:?}"),
        }
    }

    /// Hello + OpenModel; returns the model info and the tracked initial cut.
    pub async fn open(&mut self) -> (ModelInfo, CutTracker) {
        self.hello().await;
        self.send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        let info = match self.recv().await {
            Some(ServerMsg::ModelInfo(info)) => info,
            other => panic!("expected ModelInfo, got {other:?}"),
        };
        let mut tracker = CutTracker::default();
        tracker.apply(&self.expect_update().await);
        (info, tracker)
    }

    pub async fn expect_update(&mut self) -> Update {
        match self.recv().await {
            Some(ServerMsg::Update(update)) => update,
            other => panic!("expected Update, got {other:?}"),
        }
    }

    pub async fn expect_error(&mut self, code: cas_protocol::msg::ErrorCode) {
        match self.recv().await {
            Some(ServerMsg::Error { code: got, .. }) => assert_eq!(got, code),
            other => panic!("expected Error {code:?}, got {other:?}"),
        }
    }

    /// Ping/Pong round trip: the session is alive and in sync.
    pub async fn ping(&mut self, nonce: u64) {
        self.send(&ClientMsg::Ping { nonce }).await;
        assert_eq!(self.recv().await, Some(ServerMsg::Pong { nonce }));
    }
}

/// The client's view of its cut, checked against every Update's length and digest.
#[derive(Debug, Default, Clone)]
pub struct CutTracker {
    pub cut: HashSet<NodeId>,
    pub record_len: Option<usize>,
    pub updates: usize,
    pub payload_bytes: usize,
}

impl CutTracker {
    pub fn resumed(cut: &[NodeId]) -> Self {
        Self {
            cut: cut.iter().copied().collect(),
            ..Self::default()
        }
    }

    pub fn apply(&mut self, update: &Update) {
        for op in &update.ops {
            match op {
                DeltaOp::Root { record } => {
                    self.cut = HashSet::from([NodeId::ROOT]);
                    self.record_len = Some(record.len());
                }
                DeltaOp::Split { node, children } => {
                    assert!(self.cut.remove(node), "split of {node:?} not in the cut");
                    let [a, b] = node.children().expect("children ids");
                    assert!(self.cut.insert(a) && self.cut.insert(b));
                    if let Some(len) = self.record_len {
                        assert_eq!(children.len(), 2 * len, "split payload size");
                    }
                }
                DeltaOp::Merge { node } => {
                    let [a, b] = node.children().expect("children ids");
                    assert!(
                        self.cut.remove(&a) && self.cut.remove(&b),
                        "merge of {node:?}"
                    );
                    assert!(self.cut.insert(*node));
                }
            }
        }
        assert_eq!(
            self.cut.len(),
            update.cut_len as usize,
            "cut length after update {}",
            update.seq
        );
        assert_eq!(
            cut_digest(self.cut.iter().copied()),
            update.cut_digest,
            "cut digest after update {}",
            update.seq
        );
        self.updates += 1;
        self.payload_bytes += update.payload_bytes();
    }
}

/// Camera number `step` of an orbit around the model at `dist` bounding-box radii.
pub fn orbit_view(info: &ModelInfo, seq: u32, step: u32, dist: f32) -> View {
    let q = &info.codec.quant;
    let centre: [f32; 3] = std::array::from_fn(|i| 0.5 * (q.bbox_min[i] + q.bbox_max[i]));
    let radius = (0..3)
        .map(|i| (q.bbox_max[i] - q.bbox_min[i]).powi(2))
        .sum::<f32>()
        .sqrt()
        * 0.5;
    let angle = step as f32 * 0.4;
    let d = dist * radius.max(1e-3);
    View {
        seq,
        camera: Camera {
            eye: [
                centre[0] + d * angle.cos(),
                centre[1] + 0.3 * d,
                centre[2] + d * angle.sin(),
            ],
            target: centre,
            up: [0.0, 1.0, 0.0],
            fov_y_rad: 0.9,
            near: 0.01 * d,
            far: 10.0 * d,
        },
        viewport_px: [256, 256],
        mode: ViewMode::ViewDependent,
        budget_bytes: None,
    }
}

/// A well-behaved client that orbits and checks every Update, until told to stop.
pub struct Healthy {
    stop: watch::Sender<bool>,
    task: JoinHandle<(usize, usize)>,
}

impl Healthy {
    pub async fn start(server: &TestServer, kind: Kind) -> Self {
        let mut client = Client::connect(server, kind).await;
        let (info, mut tracker) = client.open().await;
        let (stop, stopped) = watch::channel(false);
        let task = tokio::spawn(async move {
            let mut step = 0u32;
            let mut ops = 0usize;
            // At least a few updates, then until stopped.
            while step < 4 || !*stopped.borrow() {
                step += 1;
                // Alternate near and far so both splits and merges happen.
                let dist = if step % 6 < 3 { 1.5 } else { 4.0 };
                client
                    .send(&ClientMsg::View(orbit_view(&info, step, step, dist)))
                    .await;
                let update = client.expect_update().await;
                assert_eq!(update.view_seq, step);
                tracker.apply(&update);
                ops += update.ops.len();
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            client.ping(7).await;
            (tracker.updates, ops)
        });
        Self { stop, task }
    }

    /// Stops the client and returns how many updates it verified.
    pub async fn finish(self) -> usize {
        let _ = self.stop.send(true);
        let (verified, ops) = timeout(STEP, self.task)
            .await
            .expect("healthy client finished")
            .expect("healthy client");
        assert!(
            verified >= 5,
            "healthy client verified only {verified} updates"
        );
        // The orbit alternates near and far, so the cut really changes under the checks.
        assert!(ops > 0, "healthy client's views never changed its cut");
        verified
    }
}

/// Both healthy clients, one per transport.
pub struct HealthyPair(Healthy, Healthy);

impl HealthyPair {
    pub async fn start(server: &TestServer) -> Self {
        Self(
            Healthy::start(server, Kind::Tcp).await,
            Healthy::start(server, Kind::Ws).await,
        )
    }

    pub async fn finish(self) {
        self.0.finish().await;
        self.1.finish().await;
    }
}
