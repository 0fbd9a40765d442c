//! The streaming session over real sockets: an in-process server on loopback port 0 (TCP and
//! WebSocket) and the client library's connection and session, on real archives. A shadow
//! mirror fed the same Views must produce byte-identical Updates, so after every update the
//! client's cut is compared node for node with the server's mirror (the digest is checked by
//! the session itself). Resume after a dropped connection must re-send no node.

// Test helpers outside #[test] functions fail loudly too.
#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use cas_client::connection::Connection;
use cas_client::session::ClientSession;
use cas_protocol::msg::{
    ClientMsg, DeltaOp, ServerMsg, Update, ViewMode, canonical_order, encode_server,
};
use cas_server::cut::{CutMirror, ServedModel};
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use common::{BUNNY, BUNNY_DP, LION, Model, TEAPOT_DP, check_update, sequence, served, view};
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::time::timeout;

const STEP: Duration = Duration::from_secs(20);

struct Server {
    tcp: SocketAddr,
    http: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
}

impl Server {
    async fn start(models: &[Arc<ServedModel>]) -> Self {
        let entries = models
            .iter()
            .map(|m| ModelEntry::shared(Arc::clone(m)))
            .collect();
        let limits = Limits {
            views_per_sec: 10_000.0,
            view_burst: 1_000.0,
            ..Limits::default()
        };
        let state = Arc::new(ServerState::new("e2e", entries, limits, None).unwrap());
        let tcp = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let http = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let (tcp_addr, http_addr) = (tcp.local_addr().unwrap(), http.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let listeners = Listeners {
            tcp: Some(tcp),
            http: Some(http),
            ..Listeners::default()
        };
        tokio::spawn(net::run(listeners, state, async move {
            let _ = stopped.await;
        }));
        Server {
            tcp: tcp_addr,
            http: http_addr,
            stop: Some(stop),
        }
    }

    fn url(&self, ws: bool) -> String {
        if ws {
            format!("ws://{}/ws", self.http)
        } else {
            format!("tcp://{}", self.tcp)
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }
}

async fn recv(conn: &mut Connection) -> ServerMsg {
    timeout(STEP, conn.recv())
        .await
        .expect("server answered in time")
        .expect("message")
}

async fn recv_update(conn: &mut Connection) -> Update {
    match recv(conn).await {
        ServerMsg::Update(u) => u,
        other => panic!("expected an Update, got {other:?}"),
    }
}

async fn hello(url: &str) -> Connection {
    let mut conn = timeout(STEP, Connection::connect(url))
        .await
        .unwrap()
        .unwrap();
    conn.send(&ClientMsg::hello("e2e")).await.unwrap();
    assert!(matches!(recv(&mut conn).await, ServerMsg::Welcome { .. }));
    conn
}

/// Opens `model` and flies its approach/orbit/retreat, checking each update against the shadow.
async fn fly(
    url: &str,
    model: &Model,
    served: &Arc<ServedModel>,
    mode: ViewMode,
    budget: Option<u32>,
) -> usize {
    let mut conn = hello(url).await;
    conn.send(&ClientMsg::OpenModel {
        name: model.name.into(),
    })
    .await
    .unwrap();
    let ServerMsg::ModelInfo(info) = recv(&mut conn).await else {
        panic!("no ModelInfo")
    };
    assert_eq!(info, served.info());
    let (mut shadow, expected_first) = CutMirror::new(Arc::clone(served));
    let mut session = ClientSession::new(info);
    let first = recv_update(&mut conn).await;
    assert_eq!(first, expected_first);
    session.apply(&first).unwrap();
    let mut largest_cut = 0;
    for (i, camera) in sequence(model, served, 10).into_iter().enumerate() {
        let v = view(i as u32 + 1, camera, mode, budget);
        conn.send(&ClientMsg::View(v)).await.unwrap();
        let update = recv_update(&mut conn).await;
        let expected = shadow.apply_view(&v).unwrap();
        // A packed Update arrives in canonical order; compare in that order.
        assert_eq!(
            canonical_order(&update).ops,
            canonical_order(&expected).ops,
            "frame {i}: the server refined differently"
        );
        assert_eq!(update.view_seq, v.seq);
        session.apply(&update).unwrap();
        check_update(&shadow, &session, &update, &v);
        largest_cut = largest_cut.max(session.cut_len());
    }
    conn.send(&ClientMsg::Bye).await.unwrap();
    largest_cut
}

/// The models of `list` whose inputs exist, served together; `None` when none does.
async fn serve(list: [Model; 2]) -> Option<(Vec<(Model, Arc<ServedModel>)>, Server)> {
    let models: Vec<(Model, Arc<ServedModel>)> = list
        .into_iter()
        .filter_map(|m| served(&m).map(|s| (m, s)))
        .collect();
    if models.is_empty() {
        return None;
    }
    let all: Vec<_> = models.iter().map(|(_, s)| Arc::clone(s)).collect();
    let server = Server::start(&all).await;
    Some((models, server))
}

/// Differential points stream the same way: the same mirror, view-dependent and on-demand
/// refinement, budgets, and the client's cut decodes to DPs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn differential_bunny_and_teapot_over_tcp_and_websocket() {
    let Some((models, server)) = serve([BUNNY_DP, TEAPOT_DP]).await else {
        return;
    };
    for (model, served) in &models {
        assert_eq!(
            served.info().codec.kind,
            cas_protocol::quant::ModelKind::Differential
        );
        let leaves = served.info().input_points as usize;
        let cut = fly(
            &server.url(false),
            model,
            served,
            ViewMode::ViewDependent,
            None,
        )
        .await;
        // Close up, most visible DPs are refined to their leaves.
        assert!(
            cut > leaves / 4,
            "{}: cut of {cut} for {leaves} DPs",
            model.name
        );
        let window = ViewMode::OnDemand {
            window_px: [256, 256, 768, 768],
        };
        let cut = fly(&server.url(true), model, served, window, Some(4_000)).await;
        assert!(cut > 100, "{}: on-demand cut of {cut}", model.name);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bunny_and_lion_over_tcp() {
    let Some((models, server)) = serve([BUNNY, LION]).await else {
        return;
    };
    for (model, s) in &models {
        fly(&server.url(false), model, s, ViewMode::ViewDependent, None).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bunny_and_lion_over_websocket_with_budget_and_window() {
    let Some((models, server)) = serve([BUNNY, LION]).await else {
        return;
    };
    for (model, s) in &models {
        fly(
            &server.url(true),
            model,
            s,
            ViewMode::ViewDependent,
            Some(4096),
        )
        .await;
        fly(
            &server.url(true),
            model,
            s,
            ViewMode::OnDemand {
                window_px: [400, 300, 300, 200],
            },
            None,
        )
        .await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn resume_after_a_dropped_connection_resends_nothing() {
    let Some(served) = served(&BUNNY) else { return };
    let server = Server::start(std::slice::from_ref(&served)).await;
    for ws in [false, true] {
        let url = server.url(ws);
        let cameras = sequence(&BUNNY, &served, 8);
        let mut conn = hello(&url).await;
        conn.send(&ClientMsg::OpenModel {
            name: BUNNY.name.into(),
        })
        .await
        .unwrap();
        let ServerMsg::ModelInfo(info) = recv(&mut conn).await else {
            panic!("no ModelInfo")
        };
        let mut session = ClientSession::new(info);
        session.apply(&recv_update(&mut conn).await).unwrap();
        for (i, camera) in cameras.iter().take(8).enumerate() {
            conn.send(&ClientMsg::View(view(
                i as u32 + 1,
                *camera,
                ViewMode::ViewDependent,
                None,
            )))
            .await
            .unwrap();
            session.apply(&recv_update(&mut conn).await).unwrap();
        }
        // Drop the socket without a goodbye, then come back naming the cut.
        drop(conn);
        let mut conn = hello(&url).await;
        let before = conn.bytes_in();
        conn.send(&session.resume_request().unwrap()).await.unwrap();
        let ServerMsg::ModelInfo(info) = recv(&mut conn).await else {
            panic!("no ModelInfo on resume")
        };
        assert_eq!(info.name, BUNNY.name);
        let update = recv_update(&mut conn).await;
        assert_eq!(update.payload_bytes(), 0, "resume re-sent node payloads");
        let held = session.held_len();
        let stats = session.apply(&update).unwrap();
        assert_eq!((stats.payload_bytes, session.held_len()), (0, held));
        // Only the startup phase (ModelInfo: quantization and codebooks) and an empty update.
        let resume_bytes = conn.bytes_in() - before;
        let info_bytes = encode_server(&ServerMsg::ModelInfo(info)).unwrap().len() as u64;
        assert!(
            resume_bytes < info_bytes + 256,
            "resume took {resume_bytes} bytes, ModelInfo {info_bytes}"
        );
        // Streaming continues from the resumed cut; no split re-sends a held node.
        let Some(ClientMsg::Resume { cut, hollow, .. }) = session.resume_request() else {
            unreachable!()
        };
        let (mut shadow, _) = CutMirror::resume(Arc::clone(&served), &cut, &hollow).unwrap();
        for (i, camera) in cameras.iter().skip(8).take(12).enumerate() {
            let v = view(50 + i as u32, *camera, ViewMode::ViewDependent, None);
            conn.send(&ClientMsg::View(v)).await.unwrap();
            let update = recv_update(&mut conn).await;
            let expected = shadow.apply_view(&v).unwrap();
            assert_eq!(canonical_order(&update).ops, canonical_order(&expected).ops);
            for op in &update.ops {
                if let DeltaOp::Split { node, .. } = op {
                    for c in node.children().unwrap() {
                        assert!(session.record(c).is_none(), "{c:?} re-sent while held");
                    }
                }
            }
            session.apply(&update).unwrap();
            check_update(&shadow, &session, &update, &v);
        }
    }
}
