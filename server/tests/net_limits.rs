//! The limits (View coalescing, message rate, client count, session memory, idle time), each over TCP and WebSocket where the transport allows it, with two
//! healthy clients, one per transport, refining at the same time and checking the digest of
//! every Update they receive (issue "Bad input and faults").

mod net_common;

use std::time::Duration;

use cas_protocol::msg::{ClientMsg, ErrorCode, ServerMsg};
use net_common::{Client, HealthyPair, Kind, MODEL, STEP, TestServer, orbit_view, test_limits};
use tokio::time::{Instant, timeout};

const BOTH: [Kind; 2] = [Kind::Tcp, Kind::Ws];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn view_flood_is_coalesced_to_the_newest_view() {
    let limits = cas_server::net::Limits {
        views_per_sec: 20.0,
        view_burst: 1.0,
        // Healthy clients wait for each Update, so 20/s still lets them progress.
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        let (info, mut tracker) = client.open().await;
        const FLOOD: u32 = 1_000;
        for seq in 1..=FLOOD {
            client
                .send(&ClientMsg::View(orbit_view(&info, seq, seq, 2.0)))
                .await;
        }
        // Updates arrive for a few of the Views, the last one for the newest.
        let mut answered = Vec::new();
        while answered.last() != Some(&FLOOD) {
            let update = client.expect_update().await;
            tracker.apply(&update);
            answered.push(update.view_seq);
            assert!(
                answered.len() < 100,
                "flood was not coalesced: {} updates",
                answered.len()
            );
        }
        assert!(answered.windows(2).all(|w| w[0] < w[1]), "{answered:?}");
        client.ping(9).await;
    }
    let coalesced = server.state.metrics.views_coalesced();
    assert!(coalesced >= 1_500, "only {coalesced} views coalesced");
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn message_flood_beyond_the_burst_is_rate_limited_and_closed() {
    let limits = cas_server::net::Limits {
        messages_per_sec: 50.0,
        message_burst: 200.0,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        let flooding = async {
            for nonce in 0..5_000u64 {
                client.send(&ClientMsg::Ping { nonce }).await;
            }
        };
        let _ = timeout(STEP, flooding).await;
        let mut rate_limited = false;
        while let Some(msg) = client.recv().await {
            match msg {
                ServerMsg::Pong { .. } => {}
                ServerMsg::Error {
                    code: ErrorCode::RateLimited,
                    ..
                } => rate_limited = true,
                other => panic!("unexpected {other:?}"),
            }
        }
        assert!(rate_limited, "{kind:?}: flood was not rate limited");
    }
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_over_the_limit_get_too_many_clients() {
    let limits = cas_server::net::Limits {
        max_clients: 3,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let mut third = Client::tcp(server.tcp).await;
    third.hello().await;
    for kind in BOTH {
        let mut refused = Client::connect(&server, kind).await;
        // A place is taken at Hello, so the refusal answers it.
        refused.send(&ClientMsg::hello("refused")).await;
        refused.expect_error(ErrorCode::TooManyClients).await;
        refused.expect_closed().await;
    }
    drop(third);
    server.wait_sessions(2).await;
    let mut again = Client::ws(server.http).await;
    again.hello().await;
    healthy.finish().await;
    server.shutdown().await;
}

/// Sockets that connect and then say nothing (or only the stream header) hold no place under
/// `max_clients` and are dropped at the handshake deadline, so they cannot lock real clients
/// out.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_sockets_hold_no_place_and_are_dropped_at_the_handshake_deadline() {
    let limits = cas_server::net::Limits {
        max_clients: 3,
        handshake_timeout: Duration::from_millis(400),
        // All from one address here; the per-address cap has its own test below.
        handshakes_per_ip: 64,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let mut silent = Vec::new();
    for _ in 0..8 {
        silent.push(Client::tcp_raw(server.tcp).await);
        silent.push(Client::ws_raw(server.http).await);
        silent.push(Client::connect(&server, Kind::Tcp).await);
        silent.push(Client::connect(&server, Kind::Ws).await);
    }
    // The third place is free for a real client while 32 silent ones wait.
    let mut third = Client::tcp(server.tcp).await;
    third.hello().await;
    third.ping(1).await;
    let started = Instant::now();
    for mut s in silent {
        s.expect_closed().await;
    }
    let waited = started.elapsed();
    assert!(
        waited < Duration::from_secs(5),
        "silent sockets were held {waited:?}"
    );
    third.ping(2).await;
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_memory_cap_closes_the_session() {
    // A cap below any mirror: the session is told and closed, the server goes on.
    let limits = cas_server::net::Limits {
        session_memory_bytes: 1,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        client.expect_error(ErrorCode::MemoryLimit).await;
        client.expect_closed().await;
    }
    let mut client = Client::tcp(server.tcp).await;
    client.hello().await;
    client.ping(4).await;
    server.shutdown().await;
}

/// The cap counts the encoded Update a session holds until its peer reads it, not only the
/// mirror: a cap between the mirror and mirror + first Update closes the session before the
/// Update is sent.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_memory_cap_counts_the_update_it_holds() {
    let entry = net_common::model_entry();
    let (mirror, first) = cas_server::cut::CutMirror::new(std::sync::Arc::clone(&entry.served));
    let layout = cas_protocol::msg::RecordLayout::of(entry.served.codec());
    let update_bytes = cas_protocol::msg::encode_update_packed(first, layout)
        .expect("the first Update encodes")
        .len();
    assert!(update_bytes > 2, "{update_bytes}");
    let limits = cas_server::net::Limits {
        session_memory_bytes: mirror.memory_bytes() + update_bytes / 2,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let mut client = Client::tcp(server.tcp).await;
    client.hello().await;
    client
        .send(&ClientMsg::OpenModel { name: MODEL.into() })
        .await;
    assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
    client.expect_error(ErrorCode::MemoryLimit).await;
    client.expect_closed().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_are_closed_with_bye() {
    let limits = cas_server::net::Limits {
        idle_timeout: Duration::from_millis(300),
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        let started = Instant::now();
        assert_eq!(client.recv().await, Some(ServerMsg::Bye));
        client.expect_closed().await;
        assert!(started.elapsed() >= Duration::from_millis(250));
    }
    healthy.finish().await;
    server.shutdown().await;
}

/// One address may hold only `handshakes_per_ip` connections that have not said Hello yet:
/// more are closed at once, other addresses are not affected, and a greeted session gives its
/// place back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn handshakes_are_limited_per_address() {
    let limits = cas_server::net::Limits {
        handshakes_per_ip: 4,
        handshake_timeout: Duration::from_secs(20),
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let mut greeted = Client::tcp(server.tcp).await;
    greeted.hello().await;
    let mut pending = Vec::new();
    for _ in 0..4 {
        pending.push(Client::tcp_raw(server.tcp).await);
    }
    // Wait until the server has counted the four: their tasks run concurrently, so a fifth
    // connected now could take a place before the last of them.
    let deadline = Instant::now() + Duration::from_secs(10);
    while server.state.handshakes_in_progress() < 4 {
        assert!(Instant::now() < deadline, "the four were never counted");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let mut extra = Client::tcp_raw(server.tcp).await;
    extra.expect_closed().await;
    let refused_before = server.state.metrics.handshakes_refused();
    let started = Instant::now();
    for _ in 0..6 {
        Client::tcp_raw(server.tcp).await.expect_closed().await;
    }
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "refused at once, not at the 20 s deadline: {:?}",
        started.elapsed()
    );
    assert_eq!(
        server.state.metrics.handshakes_refused(),
        refused_before + 6
    );
    // Another address handshakes as usual, and the greeted session is untouched.
    let mut other = Client::tcp_from(server.tcp, std::net::Ipv4Addr::new(127, 0, 0, 3)).await;
    other.hello().await;
    greeted.ping(1).await;
    // Closing the pending four gives their places back.
    drop(pending);
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let mut again = Client::tcp_raw(server.tcp).await;
        again.send_raw(&cas_protocol::stream_header::header()).await;
        if again.recv_header().await.is_some() {
            again.send(&ClientMsg::hello("again")).await;
            assert!(matches!(
                again.recv().await,
                Some(ServerMsg::Welcome { .. })
            ));
            break;
        }
        assert!(Instant::now() < deadline, "the address stayed refused");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_are_limited_per_address() {
    let limits = cas_server::net::Limits {
        sessions_per_ip: 2,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let local = std::net::Ipv4Addr::new(127, 0, 0, 2);
    let mut first = Client::tcp_from(server.tcp, local).await;
    first.hello().await;
    let mut second = Client::tcp_from(server.tcp, local).await;
    second.hello().await;
    let mut third = Client::tcp_from(server.tcp, local).await;
    third.send(&ClientMsg::hello("third")).await;
    third.expect_error(ErrorCode::TooManyClients).await;
    third.expect_closed().await;
    // Another address is not affected, and a place comes back when a session ends.
    let mut other = Client::tcp_from(server.tcp, std::net::Ipv4Addr::new(127, 0, 0, 3)).await;
    other.hello().await;
    second.send(&ClientMsg::Bye).await;
    second.expect_closed().await;
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let mut again = Client::tcp_from(server.tcp, local).await;
        again.send(&ClientMsg::hello("again")).await;
        match again.recv().await {
            Some(ServerMsg::Welcome { .. }) => break,
            Some(ServerMsg::Error {
                code: ErrorCode::TooManyClients,
                ..
            }) => {}
            other => panic!("unexpected {other:?}"),
        }
        assert!(Instant::now() < deadline, "the place never came back");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    first.ping(1).await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reopening_a_model_in_a_loop_is_rate_limited_not_served() {
    let limits = cas_server::net::Limits {
        opens_per_sec: 0.01,
        open_burst: 2.0,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    for kind in [Kind::Tcp, Kind::Ws] {
        let mut client = Client::connect(&server, kind).await;
        client.open().await;
        // Opens that fail send no model and cost nothing from the rate.
        for _ in 0..5 {
            client
                .send(&ClientMsg::OpenModel {
                    name: "nope".into(),
                })
                .await;
            client.expect_error(ErrorCode::UnknownModel).await;
        }
        // The second of the burst: a reopen is served.
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        client.expect_update().await;
        let sent_before = server.state.metrics.updates();
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        client.expect_error(ErrorCode::RateLimited).await;
        client
            .send(&ClientMsg::Resume {
                model: MODEL.into(),
                cut: vec![cas_protocol::NodeId(1)],
                hollow: Vec::new(),
            })
            .await;
        client.expect_error(ErrorCode::RateLimited).await;
        assert_eq!(
            server.state.metrics.updates(),
            sent_before,
            "no Update for a refused open"
        );
        // The session goes on with the model it has.
        client.ping(7).await;
    }
    server.shutdown().await;
}

/// Large models are refined on the blocking pool (here every model is "large"): the Updates
/// are exactly a shadow mirror's for the same Views, over both transports, while a second
/// client refines on the same pool.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refinement_off_the_reactor_streams_what_the_mirror_computes() {
    let limits = cas_server::net::Limits {
        inline_refine_max_nodes: 0,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let served = std::sync::Arc::clone(&server.state.model(MODEL).expect("the test model").served);
    for kind in [Kind::Tcp, Kind::Ws] {
        let mut client = Client::connect(&server, kind).await;
        let (info, mut tracker) = client.open().await;
        let (mut shadow, _) = cas_server::cut::CutMirror::new(std::sync::Arc::clone(&served));
        for step in 0..12 {
            let view = orbit_view(&info, step + 1, step, 1.5 + step as f32 * 0.3);
            client.send(&ClientMsg::View(view)).await;
            let update = client.expect_update().await;
            let expected = shadow.apply_view(&view).expect("shadow refines");
            assert_eq!(
                cas_protocol::msg::canonical_order(&update).ops,
                cas_protocol::msg::canonical_order(&expected).ops,
                "step {step}"
            );
            tracker.apply(&update);
        }
    }
    healthy.finish().await;
    server.shutdown().await;
}
