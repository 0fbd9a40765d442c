//! Faults at the message level (wrong version, no Hello, unknown model, bad cameras and
//! viewports, bad Resumes), each over TCP and WebSocket where the transport allows it, with two
//! healthy clients, one per transport, refining at the same time and checking the digest of
//! every Update they receive (issue "Bad input and faults").

mod net_common;

use cas_protocol::NodeId;
use cas_protocol::msg::{ClientMsg, ErrorCode, ServerMsg, ViewMode};
use cas_protocol::stream_header;
use cas_server::net::{LoadError, ModelEntry, ServerState};
use net_common::{
    Client, CutTracker, HealthyPair, Kind, MODEL, TestServer, orbit_view, test_limits,
};

const BOTH: [Kind; 2] = [Kind::Tcp, Kind::Ws];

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
                packed_updates: true,
                token: None,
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
async fn stream_headers_of_other_versions_and_protocols_are_refused_by_name() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    let ours = cas_protocol::msg::PROTOCOL_VERSION;
    for kind in BOTH {
        // Another version: the server answers with its own header, so the client can name
        // both versions, and closes before any message.
        let mut client = match kind {
            Kind::Tcp => Client::tcp_raw(server.tcp).await,
            Kind::Ws => Client::ws_raw(server.http).await,
        };
        client.send_raw(&stream_header::header_for(ours + 1)).await;
        let theirs = client.recv_header().await.expect("the server's header");
        assert_eq!(stream_header::check(&theirs), Ok(ours));
        client.expect_closed().await;
        // A client from before the header: its first bytes are a framed Hello. It gets one
        // Error it can decode, naming this server's version.
        let mut client = match kind {
            Kind::Tcp => Client::tcp_raw(server.tcp).await,
            Kind::Ws => Client::ws_raw(server.http).await,
        };
        client
            .send(&ClientMsg::Hello {
                version: 3,
                client_name: "old".into(),
                packed_updates: true,
                token: None,
            })
            .await;
        match client.recv().await {
            Some(ServerMsg::Error { code, message }) => {
                assert_eq!(code, ErrorCode::BadVersion);
                assert!(message.contains(&format!("version {ours}")), "{message}");
            }
            other => panic!("{other:?}"),
        }
        client.expect_closed().await;
    }
    // An HTTP request on the raw TCP port is not this protocol either.
    let mut client = Client::tcp_raw(server.tcp).await;
    client.send_raw(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n").await;
    client.expect_error(ErrorCode::BadVersion).await;
    client.expect_closed().await;
    healthy.finish().await;
    assert!(server.state.metrics.errors(ErrorCode::BadVersion) >= 5);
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
async fn resume_naming_missing_nodes_is_refused_and_a_valid_resume_sends_no_payload() {
    resume_cases(test_limits()).await;
}

/// The same with every model "large": the mirror is rebuilt on the blocking pool.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn resume_of_a_large_model_on_the_pool_behaves_the_same() {
    resume_cases(cas_server::net::Limits {
        inline_refine_max_nodes: 0,
        ..test_limits()
    })
    .await;
}

async fn resume_cases(limits: cas_server::net::Limits) {
    let server = TestServer::start(limits).await;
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
                    hollow: Vec::new(),
                })
                .await;
            client.expect_error(ErrorCode::BadResume).await;
        }
        // A valid cut, with "held without a record" naming a node of the cut, a leaf, or
        // one not in the model.
        let cut: Vec<NodeId> = tracker.cut.iter().copied().collect();
        for hollow in [
            vec![cut[0]],
            vec![NodeId(1 << 40)],
            vec![NodeId(1), NodeId(1)],
        ] {
            client
                .send(&ClientMsg::Resume {
                    model: MODEL.into(),
                    cut: cut.clone(),
                    hollow,
                })
                .await;
            client.expect_error(ErrorCode::BadResume).await;
        }
        client
            .send(&ClientMsg::Resume {
                model: "nope".into(),
                cut: vec![NodeId(1)],
                hollow: Vec::new(),
            })
            .await;
        client.expect_error(ErrorCode::UnknownModel).await;

        client.send(&tracker.resume(MODEL)).await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        let mut resumed = tracker.clone();
        resumed.payload_bytes = 0;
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
async fn several_models_are_served_side_by_side_and_duplicates_are_refused() {
    let plane = || cas_server::cut::synthetic::plane_model("plane", 10, 4).expect("plane");
    let models = vec![net_common::model_entry(), ModelEntry::new(plane())];
    let server = TestServer::start_models(test_limits(), None, models).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        let names: Vec<String> = client.hello().await.into_iter().map(|m| m.name).collect();
        assert_eq!(names, ["bunny", "plane"]);
        // Switching models in one session starts a fresh cut each time.
        for name in ["plane", MODEL, "plane"] {
            client
                .send(&ClientMsg::OpenModel { name: name.into() })
                .await;
            let Some(ServerMsg::ModelInfo(info)) = client.recv().await else {
                panic!("no ModelInfo for {name}")
            };
            assert_eq!(info.name, name);
            let mut tracker = CutTracker::default();
            tracker.apply(&client.expect_update().await);
            client
                .send(&ClientMsg::View(orbit_view(&info, 1, 1, 1.5)))
                .await;
            tracker.apply(&client.expect_update().await);
        }
    }
    healthy.finish().await;
    server.shutdown().await;
    let twice = vec![ModelEntry::new(plane()), ModelEntry::new(plane())];
    let refused = ServerState::new("x", twice, test_limits(), None);
    assert!(matches!(refused, Err(LoadError::DuplicateName(name)) if name == "plane"));
    assert!(matches!(
        ServerState::new("x", Vec::new(), test_limits(), None),
        Err(LoadError::NoModels)
    ));
}

/// Names past `MAX_NAME_BYTES` (found by the attack suite: a 1 MiB client name was taken and
/// logged): a Hello is refused and closed, an OpenModel refused without echoing the name.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversize_client_and_model_names_are_refused() {
    use cas_protocol::msg::MAX_NAME_BYTES;
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client
            .send(&ClientMsg::hello("n".repeat(MAX_NAME_BYTES + 1)))
            .await;
        client.expect_error(ErrorCode::Malformed).await;
        client.expect_closed().await;

        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        client
            .send(&ClientMsg::OpenModel {
                name: "m".repeat(64 << 10),
            })
            .await;
        match client.recv().await {
            Some(ServerMsg::Error { code, message }) => {
                assert_eq!(code, ErrorCode::UnknownModel);
                assert!(
                    message.len() < 100,
                    "the name was echoed: {} bytes",
                    message.len()
                );
            }
            other => panic!("expected UnknownModel, got {other:?}"),
        }
        // The session goes on: a model of a real name still opens.
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        assert!(
            matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))),
            "the session did not go on"
        );
    }
    healthy.finish().await;
    server.shutdown().await;
}
