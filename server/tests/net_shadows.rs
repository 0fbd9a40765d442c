//! Shadows over the wire (thesis ch. 7), from both ends, over TCP and WebSocket: a client that
//! sets a light gets, with and after its Updates, the visibility of every node of its cut, and
//! it equals what the server's own computation gives for those nodes; after a Resume and the
//! same light again, the same values; bad lights are errors and the session goes on.

mod net_common;

use std::collections::HashMap;
use std::sync::atomic::AtomicBool;

use cas_protocol::NodeId;
use cas_protocol::msg::{
    ClientMsg, ErrorCode, LightRequest, LightSource, ServerMsg, ShadowKind, visibility_byte,
};
use cas_server::shadow::{self, Light, OccluderTree, ShadowMode, ShadowParams};
use glam::Vec3;
use net_common::{
    Client, CutTracker, HealthyPair, Kind, MODEL, TestServer, orbit_view, test_limits,
};

const BOTH: [Kind; 2] = [Kind::Tcp, Kind::Ws];

fn sun(soft: bool) -> LightRequest {
    LightRequest {
        source: LightSource::Directional {
            toward: [0.4, 1.0, 0.3],
            angular_radius_rad: if soft { 0.05 } else { 0.0 },
        },
        shadows: if soft {
            ShadowKind::Soft
        } else {
            ShadowKind::Hard
        },
    }
}

/// Reads messages until a complete Shadows message of `seq` covers the whole cut; applies
/// Updates on the way. Returns every value received.
async fn collect(
    client: &mut Client,
    tracker: &mut CutTracker,
    seq: u32,
    values: &mut HashMap<NodeId, u8>,
) {
    loop {
        match client.recv().await {
            Some(ServerMsg::Update(update)) => tracker.apply(&update),
            Some(ServerMsg::Shadows(s)) => {
                assert_eq!(s.light_seq, seq, "shadows of another light");
                s.check().expect("well-formed shadows");
                for (&id, &v) in s.nodes.iter().zip(&s.visibility) {
                    assert!(
                        tracker.cut.contains(&id),
                        "shadows for {id:?}, not in the cut"
                    );
                    values.insert(id, v);
                }
                if s.complete && tracker.cut.iter().all(|id| values.contains_key(id)) {
                    return;
                }
            }
            other => panic!("expected Update or Shadows, got {other:?}"),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_light_streams_the_servers_visibility_of_the_cut_and_survives_resume() {
    let server = TestServer::start(test_limits()).await;
    let entry = server.state.model(MODEL).expect("model");
    let tree = OccluderTree::from_served(&entry.served).expect("occluders");
    for (kind, soft) in [(BOTH[0], false), (BOTH[1], true)] {
        let mut client = Client::connect(&server, kind).await;
        let (info, mut tracker) = client.open().await;
        let request = sun(soft);
        client
            .send(&ClientMsg::SetLight {
                seq: 7,
                light: Some(request),
            })
            .await;
        let mut values: HashMap<NodeId, u8> = HashMap::new();
        collect(&mut client, &mut tracker, 7, &mut values).await;
        // Refine: new nodes arrive with their visibility.
        let before = tracker.cut.len();
        for step in 0..3 {
            client
                .send(&ClientMsg::View(orbit_view(&info, step + 1, step, 2.0)))
                .await;
            collect(&mut client, &mut tracker, 7, &mut values).await;
        }
        assert!(tracker.cut.len() > before * 2, "the views refined the cut");

        // What the server's own computation gives for the cut.
        let (light, mode) = shadow::service::light_of(&request).expect("light");
        let indices: Vec<u32> = tracker
            .cut
            .iter()
            .map(|&id| entry.served.index_of(id).expect("index"))
            .collect();
        let never = AtomicBool::new(false);
        let map = shadow::compute(
            &tree,
            &light,
            &ShadowParams::default(),
            mode,
            &indices,
            &never,
        )
        .expect("computes");
        let mut differ = 0;
        for (&index, &v) in indices.iter().zip(&map.visibility) {
            let id = entry.served.node_id(index);
            if values[&id] != visibility_byte(v) {
                differ += 1;
            }
        }
        assert_eq!(
            differ,
            0,
            "{differ} of {} nodes differ ({kind:?})",
            indices.len()
        );
        let lit = values.values().filter(|&&v| v == 255).count();
        assert!(
            lit > 0 && lit < values.len(),
            "some lit, some not: {lit} of {}",
            values.len()
        );

        // Reconnect with Resume, ask for the same light: the same values, no node resent.
        drop(client);
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        client.send(&tracker.resume(MODEL)).await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        let mut resumed = tracker.clone();
        resumed.payload_bytes = 0;
        resumed.apply(&client.expect_update().await);
        assert_eq!(resumed.payload_bytes, 0);
        client
            .send(&ClientMsg::SetLight {
                seq: 8,
                light: Some(request),
            })
            .await;
        let mut again = HashMap::new();
        collect(&mut client, &mut resumed, 8, &mut again).await;
        values.retain(|id, _| tracker.cut.contains(id));
        assert_eq!(
            again, values,
            "the same light gives the same values after Resume"
        );
        // Shared: both sessions asked for this light; the model computed it once.
        assert_eq!(entry.shadows.cached_lights(), if soft { 2 } else { 1 });
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_lights_are_errors_and_the_session_goes_on() {
    let server = TestServer::start(test_limits()).await;
    let healthy = HealthyPair::start(&server).await;
    for kind in BOTH {
        let mut client = Client::connect(&server, kind).await;
        client.hello().await;
        client
            .send(&ClientMsg::SetLight {
                seq: 1,
                light: Some(sun(false)),
            })
            .await;
        client.expect_error(ErrorCode::NoModelOpen).await;
        client
            .send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        assert!(matches!(client.recv().await, Some(ServerMsg::ModelInfo(_))));
        let mut tracker = CutTracker::default();
        tracker.apply(&client.expect_update().await);
        let point = |position: [f32; 3], radius: f32, shadows| LightRequest {
            source: LightSource::Point { position, radius },
            shadows,
        };
        let directional = |toward: [f32; 3], angular_radius_rad: f32| LightRequest {
            source: LightSource::Directional {
                toward,
                angular_radius_rad,
            },
            shadows: ShadowKind::Hard,
        };
        for bad in [
            point([f32::NAN, 0.0, 0.0], 0.0, ShadowKind::Hard),
            point([0.0, f32::INFINITY, 0.0], 0.0, ShadowKind::Hard),
            point([0.0, 1.0, 0.0], -1.0, ShadowKind::Hard),
            point([0.0, 1.0, 0.0], 0.0, ShadowKind::Soft),
            point([0.0, 1.0, 0.0], f32::NAN, ShadowKind::Soft),
            directional([0.0, 0.0, 0.0], 0.0),
            directional([0.0, 1.0, 0.0], 3.0),
        ] {
            client
                .send(&ClientMsg::SetLight {
                    seq: 2,
                    light: Some(bad),
                })
                .await;
            client.expect_error(ErrorCode::BadLight).await;
        }
        client.ping(9).await;
        // Off is always fine and answers nothing.
        client
            .send(&ClientMsg::SetLight {
                seq: 3,
                light: None,
            })
            .await;
        client.ping(10).await;
    }
    // The server-side light type refuses the same inputs (no stray conversion loses one).
    assert!(
        Light::Point {
            position: Vec3::NAN,
            radius_m: 0.0
        }
        .validated()
        .is_err()
    );
    let _ = ShadowMode::Hard;
    healthy.finish().await;
    server.shutdown().await;
}
