use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, ModelInfo, Update, cut_digest};
use cas_protocol::quant::ModelKind;

use super::*;
use crate::test_fixtures::{plane_camera, plane_info, plane_record};

/// One end of a scripted link: the test plays the server.
struct Wire {
    phase: LinkPhase,
    to_client: VecDeque<ServerMsg>,
    from_client: Vec<ClientMsg>,
    bytes_in: u64,
}

#[derive(Clone)]
struct Fake(Rc<RefCell<Wire>>);

impl Fake {
    fn new() -> Self {
        Fake(Rc::new(RefCell::new(Wire {
            phase: LinkPhase::Connecting,
            to_client: VecDeque::new(),
            from_client: Vec::new(),
            bytes_in: 0,
        })))
    }
    fn set(&self, phase: LinkPhase) {
        self.0.borrow_mut().phase = phase;
    }
    fn push(&self, msg: ServerMsg) {
        self.0.borrow_mut().to_client.push_back(msg);
    }
    fn sent(&self) -> Vec<ClientMsg> {
        std::mem::take(&mut self.0.borrow_mut().from_client)
    }
}

impl Transport for Fake {
    fn phase(&self) -> LinkPhase {
        self.0.borrow().phase.clone()
    }
    fn send(&mut self, msg: &ClientMsg) -> Result<(), String> {
        self.0.borrow_mut().from_client.push(msg.clone());
        Ok(())
    }
    fn try_recv(&mut self) -> Option<Result<ServerMsg, String>> {
        let mut w = self.0.borrow_mut();
        let msg = w.to_client.pop_front()?;
        w.bytes_in += 100;
        Some(Ok(msg))
    }
    fn bytes_in(&self) -> u64 {
        self.0.borrow().bytes_in
    }
    fn bytes_out(&self) -> u64 {
        0
    }
}

fn info() -> ModelInfo {
    plane_info("plane", ModelKind::Statistical, 7, 2, 16)
}

fn record(x: f32) -> Vec<u8> {
    plane_record(x)
}

fn update(seq: u64, view_seq: u32, ops: Vec<DeltaOp>, cut: &[u64], converged: bool) -> ServerMsg {
    ServerMsg::Update(Update {
        seq,
        view_seq,
        ops,
        cut_len: cut.len() as u32,
        cut_digest: cut_digest(cut.iter().map(|&n| NodeId(n))),
        converged,
    })
}

fn camera() -> Camera {
    plane_camera()
}

fn welcome() -> ServerMsg {
    ServerMsg::Welcome {
        version: cas_protocol::msg::PROTOCOL_VERSION,
        server_name: "test".into(),
        packed_updates: true,
        models: vec![ModelSummary {
            name: "plane".into(),
            kind: ModelKind::Statistical,
            nodes: 7,
            input_points: 16,
        }],
    }
}

/// A stream that has opened "plane" and split its root: cut {2, 3}.
fn streaming(links: &mut Vec<Fake>) -> LiveStream<Fake> {
    let mut s = LiveStream::new("ws://test/ws", None, "test");
    let link = Fake::new();
    links.push(link.clone());
    let l = link.clone();
    let mut connect = move |_: &str| Ok(l.clone());
    s.tick(0.0, &mut connect);
    assert!(
        link.sent().is_empty(),
        "nothing is sent before the socket opens"
    );
    link.set(LinkPhase::Open);
    s.tick(1.0, &mut connect);
    assert!(matches!(link.sent()[..], [ClientMsg::Hello { .. }]));
    link.push(welcome());
    s.tick(2.0, &mut connect);
    assert_eq!(
        link.sent(),
        vec![ClientMsg::OpenModel {
            name: "plane".into()
        }]
    );
    assert_eq!(s.status(), &Status::Opening);
    link.push(ServerMsg::ModelInfo(info()));
    let split = DeltaOp::split(NodeId(1), [record(-0.5), record(0.5)].concat());
    link.push(update(
        1,
        0,
        vec![
            DeltaOp::Root {
                record: Some(record(0.0)),
            },
            split,
        ],
        &[2, 3],
        true,
    ));
    s.tick(3.0, &mut connect);
    assert_eq!(s.status(), &Status::Streaming);
    assert!(s.take_opened().is_some());
    assert!(s.take_cut_changed());
    s
}

#[test]
fn handshake_open_and_views_until_settled() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    let link = links[0].clone();
    assert_eq!(s.session().map(ClientSession::cut_len), Some(2));
    assert!(!s.settled(), "no View answered yet");
    let seq = s
        .send_view(0.0, &camera(), [64, 64], ViewMode::ViewDependent, None)
        .expect("sent");
    assert!(matches!(link.sent()[..], [ClientMsg::View(View { seq: q, .. })] if q == seq));
    let merge = DeltaOp::merge(NodeId(1));
    link.push(update(2, seq, vec![merge], &[1], true));
    s.tick(4.0, &mut |_| Err("unused".into()));
    assert!(!s.settled(), "an answer with ops may not be the last");
    assert!(s.take_cut_changed());
    let seq = s
        .send_view(0.0, &camera(), [64, 64], ViewMode::ViewDependent, None)
        .expect("sent");
    link.push(update(3, seq, Vec::new(), &[1], true));
    s.tick(5.0, &mut |_| Err("unused".into()));
    assert!(s.settled());
    assert!(!s.take_cut_changed());
    assert_eq!(s.totals.updates, 3);
    assert_eq!(s.bytes_in(), 500);
}

#[test]
fn a_lost_link_reconnects_and_resumes_the_held_cut() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    s.send_view(0.0, &camera(), [64, 64], ViewMode::ViewDependent, None);
    links[0].set(LinkPhase::Closed("1006".into()));
    s.tick(10.0, &mut |_| panic!("no reconnect before the retry delay"));
    assert_eq!(s.status(), &Status::Reconnecting { attempt: 1 });
    assert_eq!(s.status().label(), "reconnecting (attempt 1)");
    assert_eq!(
        s.views_in_flight(),
        0,
        "the View in flight died with the link"
    );
    assert_eq!(s.wake_at_ms(), Some(10.0 + RETRY_FIRST_MS));
    s.tick(100.0, &mut |_| panic!("still too early"));
    let fresh = Fake::new();
    let f = fresh.clone();
    s.tick(10.0 + RETRY_FIRST_MS, &mut |_| Ok(f.clone()));
    fresh.set(LinkPhase::Open);
    s.tick(300.0, &mut |_| panic!("connected already"));
    assert!(matches!(fresh.sent()[..], [ClientMsg::Hello { .. }]));
    fresh.push(welcome());
    s.tick(301.0, &mut |_| panic!("connected already"));
    match &fresh.sent()[..] {
        [ClientMsg::Resume { model, cut, .. }] => {
            assert_eq!(model, "plane");
            let mut ids: Vec<u64> = cut.iter().map(|n| n.0).collect();
            ids.sort_unstable();
            assert_eq!(ids, vec![2, 3]);
        }
        other => panic!("expected Resume, got {other:?}"),
    }
    assert_eq!(s.status(), &Status::Resuming);
    fresh.push(ServerMsg::ModelInfo(info()));
    fresh.push(update(0, 0, Vec::new(), &[2, 3], true));
    s.tick(302.0, &mut |_| panic!("connected already"));
    assert_eq!(s.status(), &Status::Streaming);
    assert_eq!(s.totals.resumes, 1);
    assert!(
        s.take_opened().is_none(),
        "a resumed model is not re-opened"
    );
    assert!(!s.take_cut_changed(), "nothing was re-sent");
    assert!(!s.settled(), "the camera must be reported again");
    assert_eq!(s.bytes_in(), 300 + 300);
    assert_eq!(s.connection_bytes_in(), 300);
    assert_eq!(s.totals.connections, 2);
}

#[test]
fn a_refused_resume_opens_the_model_again() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    links[0].set(LinkPhase::Closed("gone".into()));
    s.tick(10.0, &mut |_| panic!("too early"));
    let fresh = Fake::new();
    fresh.set(LinkPhase::Open);
    let f = fresh.clone();
    s.tick(1000.0, &mut |_| Ok(f.clone()));
    fresh.push(welcome());
    s.tick(1001.0, &mut |_| panic!("connected"));
    fresh.sent();
    fresh.push(ServerMsg::Error {
        code: ErrorCode::BadResume,
        message: "unknown node".into(),
    });
    s.tick(1002.0, &mut |_| panic!("connected"));
    assert_eq!(
        fresh.sent(),
        vec![ClientMsg::OpenModel {
            name: "plane".into()
        }]
    );
    assert!(s.session().is_none());
    assert_eq!(s.status(), &Status::Opening);
}

#[test]
fn an_unknown_model_fails_for_good() {
    let mut s: LiveStream<Fake> = LiveStream::new("ws://test/ws", Some("nope".into()), "test");
    let link = Fake::new();
    link.set(LinkPhase::Open);
    let l = link.clone();
    s.tick(0.0, &mut |_| Ok(l.clone()));
    link.push(welcome());
    s.tick(1.0, &mut |_| panic!("connected"));
    assert!(link.sent().contains(&ClientMsg::OpenModel {
        name: "nope".into()
    }));
    link.push(ServerMsg::Error {
        code: ErrorCode::UnknownModel,
        message: "nope".into(),
    });
    s.tick(2.0, &mut |_| panic!("connected"));
    assert!(matches!(s.status(), Status::Failed(_)));
    s.tick(5000.0, &mut |_| {
        panic!("a failed stream does not reconnect")
    });
}

#[test]
fn the_token_goes_in_hello_and_a_refusal_is_final() {
    let mut s: LiveStream<Fake> = LiveStream::new("ws://test/ws", None, "test");
    s.set_token(Some("cas1.a.b".into()));
    let link = Fake::new();
    link.set(LinkPhase::Open);
    let l = link.clone();
    s.tick(0.0, &mut |_| Ok(l.clone()));
    assert!(link.sent().iter().any(|m| matches!(
        m,
        ClientMsg::Hello { token: Some(t), .. } if t == "cas1.a.b"
    )));
    link.push(ServerMsg::Error {
        code: ErrorCode::Unauthorized,
        message: "the access token expired 5 s ago".into(),
    });
    s.tick(1.0, &mut |_| panic!("connected"));
    assert!(matches!(s.status(), Status::Failed(why) if why.contains("expired")));
    assert_eq!(s.refused(), Some(ErrorCode::Unauthorized));
    s.tick(5000.0, &mut |_| {
        panic!("a refused stream does not reconnect")
    });
}

#[test]
fn a_bad_update_drops_the_link_and_keeps_the_cut() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    // Digest of a cut the client does not have.
    links[0].push(update(2, 0, Vec::new(), &[4, 5], true));
    s.tick(4.0, &mut |_| panic!("too early"));
    assert!(matches!(s.status(), Status::Reconnecting { .. }));
    assert_eq!(s.session().map(ClientSession::cut_len), Some(2));
    assert!(
        s.last_error
            .as_deref()
            .is_some_and(|e| e.contains("bad update"))
    );
}

#[test]
fn a_server_that_is_not_up_yet_is_retried() {
    let mut s: LiveStream<Fake> = LiveStream::new("ws://test/ws", None, "test");
    s.tick(0.0, &mut |_| Err("refused".into()));
    assert_eq!(s.status(), &Status::Connecting);
    s.tick(1.0, &mut |_| panic!("too early"));
    let link = Fake::new();
    link.set(LinkPhase::Closed("refused".into()));
    let l = link.clone();
    s.tick(RETRY_FIRST_MS, &mut |_| Ok(l.clone()));
    assert_eq!(
        s.status(),
        &Status::Connecting,
        "never connected: not 'reconnecting'"
    );
    assert_eq!(s.wake_at_ms(), Some(3.0 * RETRY_FIRST_MS));
}

#[test]
fn a_front_end_that_picks_the_model_opens_it_when_asked() {
    let mut s = LiveStream::new("tcp://test", None, "test").wait_for_open();
    let link = Fake::new();
    link.set(LinkPhase::Open);
    let l = link.clone();
    let mut connect = move |_: &str| Ok(l.clone());
    s.tick(0.0, &mut connect);
    assert!(matches!(link.sent()[..], [ClientMsg::Hello { .. }]));
    link.push(welcome());
    s.tick(1.0, &mut connect);
    assert_eq!(s.status(), &Status::Connected);
    assert!(link.sent().is_empty(), "no model is opened unasked");
    assert!(!s.view_due(true, 1e6), "no View before a model is open");
    s.request_open("plane");
    assert_eq!(
        link.sent(),
        vec![ClientMsg::OpenModel {
            name: "plane".into()
        }]
    );
    assert_eq!(s.status(), &Status::Opening);
    assert_eq!(s.wanted_model(), Some("plane"));
}

#[test]
fn a_first_connect_that_fails_is_fatal_only_when_asked() {
    for fatal in [false, true] {
        let s = LiveStream::<Fake>::new("tcp://test", None, "test");
        let mut s = if fatal { s.first_connect_fatal() } else { s };
        s.tick(0.0, &mut |_| Err("refused".into()));
        if fatal {
            assert_eq!(s.status(), &Status::Failed("refused".into()));
            assert_eq!(s.wake_at_ms(), None);
        } else {
            assert_eq!(s.status(), &Status::Connecting);
            assert_eq!(s.wake_at_ms(), Some(RETRY_FIRST_MS));
        }
        assert_eq!(s.last_error.as_deref(), Some("refused"));
    }
}

#[test]
fn views_are_rate_limited_and_wait_for_the_answer() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    let link = links[0].clone();
    assert!(s.view_due(false, 0.0), "nothing asked yet: not settled");
    let seq = s
        .send_view(0.0, &camera(), [64, 64], ViewMode::ViewDependent, None)
        .expect("sent");
    assert!(!s.view_due(true, 1e3), "one View in flight at a time");
    link.push(update(2, seq, Vec::new(), &[2, 3], true));
    s.tick(5.0, &mut |_| Err("unused".into()));
    assert_eq!(s.last_latency_ms, Some(5.0));
    assert!(s.settled());
    assert!(
        !s.view_due(false, 1e3),
        "settled and the camera did not move"
    );
    let min_gap_ms = 1e3 / VIEWS_PER_SECOND;
    assert!(
        !s.view_due(true, min_gap_ms - 1.0),
        "too soon after the last"
    );
    assert!(s.view_due(true, min_gap_ms));
}

fn sun(x: f32) -> cas_protocol::msg::LightRequest {
    cas_protocol::msg::LightRequest {
        source: cas_protocol::msg::LightSource::Directional {
            toward: [x, 0.0, 1.0],
            angular_radius_rad: 0.0,
        },
        shadows: cas_protocol::msg::ShadowKind::Hard,
    }
}

fn set_lights(sent: &[ClientMsg]) -> Vec<(u32, Option<cas_protocol::msg::LightRequest>)> {
    sent.iter()
        .filter_map(|m| match m {
            ClientMsg::SetLight { seq, light } => Some((*seq, *light)),
            _ => None,
        })
        .collect()
}

#[test]
fn a_dragged_light_is_rate_limited_its_values_applied_and_asked_again_after_resume() {
    let mut links = Vec::new();
    let mut s = streaming(&mut links);
    let link = links[0].clone();
    let mut connect = |_: &str| -> Result<Fake, String> { panic!("connected already") };
    // A slider dragged over ten frames in 50 ms: one SetLight now, the last value after.
    for i in 0..10 {
        s.set_light(Some(sun(i as f32 * 0.1)));
        s.tick(10.0 + i as f64 * 5.0, &mut connect);
    }
    let first = set_lights(&link.sent());
    assert_eq!(first.len(), 1, "{first:?}");
    assert_eq!(first[0].1, Some(sun(0.0)));
    s.tick(10.0 + 1e3 / LIGHTS_PER_SECOND, &mut connect);
    let last = set_lights(&link.sent());
    assert_eq!(last.len(), 1, "{last:?}");
    let (seq, light) = last[0];
    assert_eq!(light, Some(sun(9.0 * 0.1)));
    // Its values are applied (and one of an older light is not).
    let shadows = |light_seq, v| {
        ServerMsg::Shadows(cas_protocol::msg::ShadowUpdate {
            light_seq,
            nodes: vec![NodeId(2), NodeId(3)],
            visibility: vec![0, v],
            complete: true,
        })
    };
    link.push(shadows(first[0].0, 7));
    link.push(shadows(seq, 255));
    s.tick(400.0, &mut connect);
    let session = s.session().expect("session");
    assert_eq!(session.visibility(NodeId(3)), Some(1.0));
    assert_eq!(session.visibility(NodeId(2)), Some(0.0));
    assert!(session.shadows_complete());
    assert_eq!(s.totals.shadow_values, 2);
    assert!(s.take_cut_changed(), "the stores re-sync their visibility");
    // Shadows for a node the client does not hold: the link is dropped, the cut kept.
    link.push(ServerMsg::Shadows(cas_protocol::msg::ShadowUpdate {
        light_seq: seq,
        nodes: vec![NodeId(99)],
        visibility: vec![1],
        complete: false,
    }));
    s.tick(500.0, &mut connect);
    assert_eq!(s.status(), &Status::Reconnecting { attempt: 1 });
    // After the Resume the light is asked for again, and the old values stay meanwhile.
    let fresh = Fake::new();
    let f = fresh.clone();
    s.tick(500.0 + RETRY_FIRST_MS, &mut |_| Ok(f.clone()));
    fresh.set(LinkPhase::Open);
    fresh.push(welcome());
    s.tick(900.0, &mut |_| panic!("connected already"));
    fresh.push(ServerMsg::ModelInfo(info()));
    fresh.push(update(0, 0, Vec::new(), &[2, 3], true));
    s.tick(901.0, &mut |_| panic!("connected already"));
    assert_eq!(s.status(), &Status::Streaming);
    let again = set_lights(&fresh.sent());
    assert_eq!(again.len(), 1, "{again:?}");
    assert_eq!(again[0].1, Some(sun(9.0 * 0.1)));
    assert_eq!(
        s.session().expect("session").visibility(NodeId(2)),
        Some(0.0)
    );
    // A refused light turns shadows off without ending the stream.
    fresh.push(ServerMsg::Error {
        code: ErrorCode::BadLight,
        message: "no".into(),
    });
    s.tick(902.0, &mut |_| panic!("connected already"));
    assert_eq!(s.status(), &Status::Streaming);
    assert_eq!(s.light(), None);
    assert_eq!(s.session().expect("session").visibility(NodeId(2)), None);
}
