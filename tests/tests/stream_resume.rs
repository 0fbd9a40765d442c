//! The shared session client (`cas_client::remote::RemoteSession`, what `probe` and `load`
//! drive) against a real server that is stopped and started again mid-orbit on the same
//! ports, over TCP and WebSocket: the client reconnects, resumes with its cut, receives no
//! node payload it already held, and ends on the cut of a client that flew the same path
//! without the restart.
//! Restarted with another build of the model under the same name, the Resume is answered with
//! a different ModelInfo: the client opens afresh and counts what came again.
//! The desktop viewer's controller (the browser's stream machine over the viewer's link)
//! survives the same restart.

#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use cas_client::app::controller::{Controller, ViewRequest};
use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::live::Status;
use cas_client::remote::{RemoteSession, Retry};
use cas_client::render::NodeStore;
use cas_protocol::msg::{Camera, ViewMode};
use cas_server::archive::Archive;
use cas_server::cut::ServedModel;
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use common::{BUNNY, VIEWPORT, served};
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

const RETRY: Retry = Retry {
    attempts: 20,
    first_delay: Duration::from_millis(50),
    max_delay: Duration::from_millis(500),
};

/// A server on fixed loopback ports that can be stopped and started again on them.
struct Server {
    tcp: SocketAddr,
    http: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<()>>,
}

impl Server {
    async fn start(model: &Arc<ServedModel>, tcp: SocketAddr, http: SocketAddr) -> Self {
        let entry = ModelEntry::shared(Arc::clone(model));
        let limits = Limits {
            views_per_sec: 10_000.0,
            view_burst: 1_000.0,
            shutdown_grace: Duration::from_millis(200),
            ..Limits::default()
        };
        let state = Arc::new(ServerState::new("resume", vec![entry], limits, None).unwrap());
        let tcp = TcpListener::bind(tcp).await.unwrap();
        let http = TcpListener::bind(http).await.unwrap();
        let (tcp_addr, http_addr) = (tcp.local_addr().unwrap(), http.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let listeners = Listeners {
            tcp: Some(tcp),
            http: Some(http),
            ..Listeners::default()
        };
        let task = tokio::spawn(net::run(listeners, state, async move {
            let _ = stopped.await;
        }));
        Server {
            tcp: tcp_addr,
            http: http_addr,
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// Stops serving and waits until the ports are free again.
    async fn stop(mut self) -> (SocketAddr, SocketAddr) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap();
        }
        (self.tcp, self.http)
    }

    fn url(&self, ws: bool) -> String {
        if ws {
            format!("ws://{}/ws", self.http)
        } else {
            format!("tcp://{}", self.tcp)
        }
    }
}

/// Steps `camera` until the server says the cut has converged; returns the cut digest.
async fn converge(client: &mut RemoteSession, camera: Camera) -> u64 {
    for _ in 0..50 {
        let stats = client
            .step_resuming(camera, VIEWPORT, ViewMode::ViewDependent, None, &RETRY)
            .await
            .unwrap();
        if stats.converged && stats.ops == 0 {
            return client.session().unwrap().digest();
        }
    }
    panic!("no convergence in 50 views");
}

/// The same model built with another leaf size: same name, other tree.
fn rebuilt_bunny() -> Option<Arc<ServedModel>> {
    let input = common::input_path(&BUNNY)?;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bunny.cas");
    let options = cas_server::cli::build::BuildOptions {
        params: cas_server::sp::BuildParams {
            leaf_size: 8,
            ..cas_server::sp::BuildParams::default()
        },
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    cas_server::cli::build::build_archive(
        &[input],
        &options,
        &out,
        &cas_server::cli::progress::NoProgress,
    )
    .unwrap();
    let archive = Archive::open(&out).unwrap();
    Some(Arc::new(
        ServedModel::from_archive("bunny", &archive).unwrap(),
    ))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_server_is_resumed_without_resending_held_nodes() {
    let Some(model) = served(&BUNNY) else {
        return;
    };
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let path = CameraPath::parse("orbit:3,12").unwrap();
    for ws in [false, true] {
        let server = Server::start(&model, any, any).await;
        let url = server.url(ws);
        let mut client = RemoteSession::open(&url, "bunny", "resume-test")
            .await
            .unwrap();
        let cameras: Vec<Camera> = path.cameras(client.frame().unwrap()).collect();
        for &camera in &cameras[..4] {
            client
                .step_resuming(camera, VIEWPORT, ViewMode::ViewDependent, None, &RETRY)
                .await
                .unwrap();
        }
        let held = client.session().unwrap().cut_len();
        let (tcp, http) = server.stop().await;
        // Started again on the same ports a little later; the client retries meanwhile.
        let restart = tokio::spawn(async move {
            tokio::time::sleep(Duration::from_millis(300)).await;
            Server::start(&served(&BUNNY).unwrap(), tcp, http).await
        });
        let mut resumed_frames = 0;
        for &camera in &cameras[4..] {
            let stats = client
                .step_resuming(camera, VIEWPORT, ViewMode::ViewDependent, None, &RETRY)
                .await
                .unwrap();
            resumed_frames += stats.resumes;
        }
        let server = restart.await.unwrap();
        assert!(held > 1, "the orbit refined nothing before the restart");
        assert_eq!(client.resumes, 1, "ws={ws}");
        assert_eq!(resumed_frames, 1, "ws={ws}");
        assert_eq!(client.resent_payload_bytes, 0, "ws={ws}");
        // A client that flew the same orbit without the restart ends on the same cut (the
        // converged cut depends on the way there: a node splits above SPLIT_ABOVE_PX but merges
        // only below MERGE_BELOW_PX).
        let last = *cameras.last().unwrap();
        let resumed_digest = converge(&mut client, last).await;
        let mut fresh = RemoteSession::open(&url, "bunny", "fresh").await.unwrap();
        for &camera in &cameras {
            fresh
                .step_resuming(camera, VIEWPORT, ViewMode::ViewDependent, None, &RETRY)
                .await
                .unwrap();
        }
        assert_eq!(converge(&mut fresh, last).await, resumed_digest, "ws={ws}");
        assert_eq!(
            fresh.session().unwrap().cut_len(),
            client.session().unwrap().cut_len()
        );
        client.close().await;
        fresh.close().await;
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_rebuilt_model_is_opened_afresh_and_what_came_again_is_counted() {
    let (Some(model), Some(rebuilt)) = (served(&BUNNY), rebuilt_bunny()) else {
        return;
    };
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = Server::start(&model, any, any).await;
    let url = server.url(false);
    let mut client = RemoteSession::open(&url, "bunny", "rebuilt-test")
        .await
        .unwrap();
    let camera = CameraPath::parse("orbit:3,12")
        .unwrap()
        .camera(0, client.frame().unwrap());
    converge(&mut client, camera).await;
    let (tcp, http) = server.stop().await;
    let server = Server::start(&rebuilt, tcp, http).await;
    let digest = converge(&mut client, camera).await;
    assert_eq!(client.resumes, 1);
    assert_eq!(client.model_info(), Some(&rebuilt.info()));
    // The root at least travels again (a different tree reuses the same ids).
    assert!(client.resent_payload_bytes > 0);
    let mut fresh = RemoteSession::open(&url, "bunny", "fresh").await.unwrap();
    assert_eq!(converge(&mut fresh, camera).await, digest);
    client.close().await;
    fresh.close().await;
    server.stop().await;
}

/// Pumps the viewer's controller (waiting on its link) until `done`.
fn pump_until(
    ctl: &mut Controller,
    store: &mut NodeStore,
    view: &dyn Fn(&Controller) -> Option<ViewRequest>,
    what: &str,
    done: impl Fn(&Controller) -> bool,
) {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while !done(ctl) {
        assert!(
            std::time::Instant::now() < deadline,
            "waiting for {what}: {} / {:?}",
            ctl.status,
            ctl.error
        );
        let v = view(ctl);
        ctl.pump(Some(Duration::from_millis(50)), Some(store), v);
    }
}

fn settled(ctl: &Controller) -> bool {
    ctl.client()
        .is_some_and(|s| s.status() == &Status::Streaming && s.settled())
}

/// The desktop viewer's controller drives the browser's stream machine over its own link:
/// a server stopped under it shows "reconnecting" with the cut still in the store, and once
/// the server is back the session resumes with nothing sent again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_viewer_reconnects_and_resumes_without_resending_held_nodes() {
    let Some(model) = served(&BUNNY) else {
        return;
    };
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    for ws in [false, true] {
        let server = Server::start(&model, any, any).await;
        let url = server.url(ws);
        let view = |ctl: &Controller| {
            let info = ctl.client()?.info()?;
            let camera = CameraPath::parse("orbit:3,12")
                .unwrap()
                .camera(0, &ModelFrame::of(info));
            Some(ViewRequest {
                camera,
                viewport_px: VIEWPORT,
                mode: ViewMode::ViewDependent,
                budget_bytes: None,
            })
        };
        let (ctl, store, held, payload) = tokio::task::spawn_blocking(move || {
            let mut ctl = Controller::new(url);
            let mut store = NodeStore::new();
            ctl.connect_and_open("bunny");
            pump_until(&mut ctl, &mut store, &view, "a converged cut", settled);
            let s = ctl.client().unwrap();
            let (held, payload) = (s.session().unwrap().cut_len(), s.totals.payload_bytes);
            (ctl, store, held, payload)
        })
        .await
        .unwrap();
        assert!(held > 1, "never refined");
        assert_eq!(store.len(), held);
        let (tcp, http) = server.stop().await;
        let (ctl, store) = tokio::task::spawn_blocking(move || {
            let (mut ctl, mut store) = (ctl, store);
            pump_until(&mut ctl, &mut store, &view, "reconnecting", |c| {
                c.status.contains("reconnecting")
            });
            (ctl, store)
        })
        .await
        .unwrap();
        println!("while reconnecting: {} / {:?}", ctl.status, ctl.error);
        assert!(
            ctl.error.as_ref().is_some_and(|e| !e.is_empty()),
            "the reason is shown"
        );
        assert_eq!(store.len(), held, "the cut stays on screen");
        let server = Server::start(&served(&BUNNY).unwrap(), tcp, http).await;
        let (ctl, store) = tokio::task::spawn_blocking(move || {
            let (mut ctl, mut store) = (ctl, store);
            pump_until(&mut ctl, &mut store, &view, "a resumed, settled cut", |c| {
                settled(c) && c.client().is_some_and(|s| s.totals.resumes == 1)
            });
            (ctl, store)
        })
        .await
        .unwrap();
        let s = ctl.client().unwrap();
        assert_eq!(s.totals.payload_bytes, payload, "ws={ws}: nodes sent again");
        assert_eq!(s.session().unwrap().cut_len(), held, "ws={ws}");
        assert_eq!(store.len(), held);
        assert_eq!(ctl.error, None);
        assert!(ctl.status.contains("resumed 1×"), "{}", ctl.status);
        drop(ctl);
        server.stop().await;
    }
}
