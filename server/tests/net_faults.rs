//! Every fault of the "Bad input and faults" list, each over TCP and (where the
//! transport allows it) WebSocket, with two healthy clients — one per transport — refining at
//! the same time and checking the digest of every Update they receive.

mod net_common;

use std::time::Duration;

use cas_protocol::NodeId;
use cas_protocol::msg::{ClientMsg, ErrorCode, ServerMsg, ViewMode};
use net_common::{
    Client, CutTracker, HealthyPair, Kind, MODEL, STEP, TestServer, orbit_view, test_limits,
};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpSocket;
use tokio::time::{Instant, timeout};

const BOTH: [Kind; 2] = [Kind::Tcp, Kind::Ws];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_bytes_get_an_error_and_a_close() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    // A well-framed payload that is not a message.
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        let garbage = [0xFFu8, 0xFE, 0x13, 0x37, 0x00, 0x42];
        match kind {
            Kind::Tcp => {
                let mut framed = (garbage.len() as u32).to_le_bytes().to_vec();
                framed.extend_from_slice(&garbage);
                client.send_raw(&framed).await;
            }
            Kind::Ws => client.send_raw(&garbage).await,
        }
        client.expect_error(ErrorCode::Malformed).await;
        client.expect_closed().await;
    }
    // An HTTP request on the raw TCP port: "GET " read as a length is far over the limit.
    let mut client = Client::tcp(server.tcp).await;
    client.send_raw(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n").await;
    client.expect_error(ErrorCode::FrameTooLarge).await;
    client.expect_closed().await;
    healthy.finish().await;
    assert!(server.state.metrics.errors(ErrorCode::Malformed) >= 2);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversize_length_prefix_is_refused_before_buffering() {
    let limits = cas_server::net::Limits {
        max_frame_bytes: 64 << 10,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let mut client = Client::tcp(server.tcp).await;
    client.hello().await;
    // Only the prefix is sent: the server must answer without waiting for 4 GiB.
    client.send_raw(&u32::MAX.to_le_bytes()).await;
    client.expect_error(ErrorCode::FrameTooLarge).await;
    client.expect_closed().await;
    let mut client = Client::tcp(server.tcp).await;
    client.send_raw(&((64u32 << 10) + 1).to_le_bytes()).await;
    client.expect_error(ErrorCode::FrameTooLarge).await;
    client.expect_closed().await;
    // WebSocket: a binary message over the limit closes the session.
    let mut client = Client::ws(server.http).await;
    client.hello().await;
    client.send_raw(&vec![0u8; 100 << 10]).await;
    client.expect_closed().await;
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn truncated_frame_then_close_ends_only_that_session() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    let Client::Tcp { mut stream, .. } = Client::tcp(server.tcp).await else {
        unreachable!()
    };
    // Announce 100 bytes, send 10, close the write side.
    stream
        .write_all(&100u32.to_le_bytes())
        .await
        .expect("write");
    stream.write_all(&[1u8; 10]).await.expect("write");
    stream.shutdown().await.expect("shutdown");
    let mut client = Client::Tcp {
        stream,
        buf: Vec::new(),
    };
    client.expect_closed().await;
    server.wait_sessions(2).await;
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slowloris_half_sent_frame_is_dropped_after_the_frame_timeout() {
    let frame_timeout = Duration::from_millis(300);
    let limits = cas_server::net::Limits {
        frame_timeout,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    // Two bytes of a prefix, then nothing.
    let mut stalled = Client::tcp(server.tcp).await;
    stalled.send_raw(&[10, 0]).await;
    // A trickle: one byte every 50 ms of a 1000-byte frame; activity must not extend the deadline.
    let mut trickle = Client::tcp(server.tcp).await;
    let started = Instant::now();
    trickle.send_raw(&1000u32.to_le_bytes()).await;
    let Client::Tcp { stream, .. } = &mut trickle else {
        unreachable!()
    };
    let mut closed_at = None;
    for _ in 0..100 {
        tokio::time::sleep(Duration::from_millis(50)).await;
        if stream.write_all(&[0]).await.is_err() {
            closed_at = Some(started.elapsed());
            break;
        }
    }
    trickle.expect_closed().await;
    let closed_at = closed_at.unwrap_or_else(|| started.elapsed());
    assert!(
        closed_at < Duration::from_secs(4),
        "trickle kept the frame open for {closed_at:?}"
    );
    stalled.expect_closed().await;
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_protocol_version_and_missing_hello_are_refused() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client
            .send(&ClientMsg::Hello {
                version: 99,
                client_name: "future".into(),
            })
            .await;
        client.expect_error(ErrorCode::BadVersion).await;
        client.expect_closed().await;
        let mut client = Client::connect(&server, kind).await;
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        client.expect_error(ErrorCode::Malformed).await;
        client.expect_closed().await;
    }
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_model_is_an_error_and_the_session_goes_on() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        let models = client.hello().await;
        assert_eq!(
            models.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(),
            [MODEL]
        );
        client
            .send(&ClientMsg::OpenModel {
                name: "no-such-model".into(),
            })
            .await;
        client.expect_error(ErrorCode::UnknownModel).await;
        client.ping(1).await;
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        let mut tracker = CutTracker::default();
        tracker.apply(&client.expect_update().await);
    }
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_inf_and_zero_size_cameras_and_viewports_are_bad_views() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        let Some(ServerMsg::ModelInfo(info)) = client.recv().await else {
            panic!("no ModelInfo")
        };
        let mut tracker = CutTracker::default();
        tracker.apply(&client.expect_update().await);
        let good = orbit_view(&info, 1, 1, 2.0);
        let bad_views: Vec<cas_protocol::msg::View> = vec![
            {
                let mut v = good;
                v.camera.eye[1] = f32::NAN;
                v
            },
            {
                let mut v = good;
                v.camera.fov_y_rad = f32::INFINITY;
                v
            },
            {
                let mut v = good;
                v.camera.far = f32::NEG_INFINITY;
                v
            },
            {
                let mut v = good;
                v.camera.fov_y_rad = 0.0;
                v
            },
            {
                let mut v = good;
                v.camera.eye = v.camera.target;
                v
            },
            {
                let mut v = good;
                v.camera.near = 0.0;
                v
            },
            {
                let mut v = good;
                v.viewport_px = [0, 0];
                v
            },
            {
                let mut v = good;
                v.viewport_px = [u32::MAX, 10];
                v
            },
            {
                let mut v = good;
                v.mode = ViewMode::OnDemand {
                    window_px: [10, 10, 0, 5],
                };
                v
            },
            {
                let mut v = good;
                v.mode = ViewMode::OnDemand {
                    window_px: [250, 0, 10, 5],
                };
                v
            },
        ];
        for view in bad_views {
            client.send(&ClientMsg::View(view)).await;
            client.expect_error(ErrorCode::BadView).await;
        }
        // The session is intact: a good view still refines correctly.
        client.send(&ClientMsg::View(good)).await;
        tracker.apply(&client.expect_update().await);
    }
    // A View before OpenModel.
    let mut client = Client::tcp(server.tcp).await;
    let _ = client.hello().await;
    let mut probe = Client::tcp(server.tcp).await;
    let (info, _) = probe.open().await;
    client
        .send(&ClientMsg::View(orbit_view(&info, 1, 1, 2.0)))
        .await;
    client.expect_error(ErrorCode::NoModelOpen).await;
    client.ping(3).await;
    healthy.finish().await;
    assert!(server.state.metrics.errors(ErrorCode::BadView) >= 20);
    server.shutdown().await;
}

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
async fn resume_naming_missing_nodes_is_refused_and_a_valid_resume_sends_no_payload() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        // A first connection refines, remembers its cut and drops.
        let mut first = Client::connect(&server, kind).await;
        let (info, mut tracker) = first.open().await;
        first
            .send(&ClientMsg::View(orbit_view(&info, 1, 2, 1.5)))
            .await;
        tracker.apply(&first.expect_update().await);
        drop(first);

        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        let bad_cuts: [Vec<NodeId>; 4] = [
            vec![],
            vec![NodeId(1 << 40)],
            vec![NodeId(0)],
            vec![NodeId(1), NodeId(2)],
        ];
        for cut in bad_cuts {
            client
                .send(&ClientMsg::Resume {
                    model: MODEL.into(),
                    cut,
                })
                .await;
            client.expect_error(ErrorCode::BadResume).await;
        }
        client
            .send(&ClientMsg::Resume {
                model: "nope".into(),
                cut: vec![NodeId(1)],
            })
            .await;
        client.expect_error(ErrorCode::UnknownModel).await;

        let cut: Vec<NodeId> = tracker.cut.iter().copied().collect();
        client
            .send(&ClientMsg::Resume {
                model: MODEL.into(),
                cut: cut.clone(),
            })
            .await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        let mut resumed = CutTracker::resumed(&cut);
        let update = client.expect_update().await;
        assert_eq!(update.payload_bytes(), 0, "resume re-sent node payloads");
        resumed.apply(&update);
        client
            .send(&ClientMsg::View(orbit_view(&info, 2, 3, 4.0)))
            .await;
        resumed.apply(&client.expect_update().await);
    }
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn disconnect_in_the_middle_of_an_update_ends_only_that_session() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    // TCP with a tiny receive buffer: read the start of a large Update, then vanish.
    for round in 0..4u32 {
        let socket = TcpSocket::new_v4().expect("socket");
        socket.set_recv_buffer_size(4096).expect("rcvbuf");
        let stream = timeout(STEP, socket.connect(server.tcp))
            .await
            .expect("connect")
            .expect("tcp");
        let mut client = Client::Tcp {
            stream,
            buf: Vec::new(),
        };
        let (info, _) = client.open().await;
        let mut view = orbit_view(&info, 1, round, 1.0);
        view.viewport_px = [4096, 4096];
        client.send(&ClientMsg::View(view)).await;
        let Client::Tcp { stream, .. } = &mut client else {
            unreachable!()
        };
        let mut head = [0u8; 104];
        timeout(STEP, stream.read_exact(&mut head))
            .await
            .expect("update starts")
            .expect("read");
        let frame_len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        assert!(
            frame_len > 4 * head.len(),
            "update of {frame_len} bytes is too small to cut"
        );
        drop(client);
    }
    // WebSocket: leave right after asking for the update.
    for round in 0..4u32 {
        let mut client = Client::ws(server.http).await;
        let (info, _) = client.open().await;
        let mut view = orbit_view(&info, 1, round, 1.0);
        view.viewport_px = [4096, 4096];
        client.send(&ClientMsg::View(view)).await;
        drop(client);
    }
    server.wait_sessions(2).await;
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
