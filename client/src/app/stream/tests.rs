//! Against a scripted fake server: a good root, then bad data (a split of a node the client
//! does not hold; a differential model) surfaces as typed errors, and the node store keeps the
//! last good cut.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use cas_protocol::NodeId;
use cas_protocol::frame;
use cas_protocol::msg::{
    ClientMsg, DeltaOp, ModelInfo, ServerMsg, Update, cut_digest, decode_client, encode_server,
};
use cas_protocol::quant::ModelKind;

use super::*;
use crate::app::link::LinkError;
use crate::render::NodeStore;
use crate::render::sync::sync_store;
use crate::test_fixtures::{plane_camera, plane_info, plane_record};

fn info(kind: ModelKind) -> ModelInfo {
    plane_info("fake", kind, 7, 2, 10)
}

fn record(x: f32) -> Vec<u8> {
    plane_record(x)
}

fn send(stream: &mut std::net::TcpStream, msg: &ServerMsg) {
    let mut out = Vec::new();
    frame::write_frame(&encode_server(msg).expect("encode"), &mut out).expect("frame");
    stream.write_all(&out).expect("write");
}

fn recv(stream: &mut std::net::TcpStream, buf: &mut Vec<u8>) -> ClientMsg {
    loop {
        if let Ok((payload, used)) = frame::parse(buf) {
            let msg = decode_client(payload).expect("decode");
            buf.drain(..used);
            return msg;
        }
        let mut chunk = [0u8; 4096];
        let n = stream.read(&mut chunk).expect("read");
        assert!(n > 0, "client closed");
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Serves one client: handshake, ModelInfo of `kind`, a root Update, then answers the first
/// View with `bad_ops`.
fn fake_server(kind: ModelKind, bad_ops: Vec<DeltaOp>) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    std::thread::spawn(move || {
        let (mut s, _) = listener.accept().expect("accept");
        crate::connection::fake_server_headers(&mut s);
        let mut buf = Vec::new();
        assert!(matches!(recv(&mut s, &mut buf), ClientMsg::Hello { .. }));
        send(
            &mut s,
            &ServerMsg::Welcome {
                version: 1,
                server_name: "fake".into(),
                models: Vec::new(),
                packed_updates: true,
            },
        );
        assert!(matches!(
            recv(&mut s, &mut buf),
            ClientMsg::OpenModel { .. }
        ));
        send(&mut s, &ServerMsg::ModelInfo(info(kind)));
        let root = Update {
            seq: 1,
            view_seq: 0,
            ops: vec![DeltaOp::Root {
                record: Some(record(0.0)),
            }],
            cut_len: 1,
            cut_digest: cut_digest([NodeId::ROOT]),
            converged: true,
        };
        send(&mut s, &ServerMsg::Update(root));
        if let ClientMsg::View(v) = recv(&mut s, &mut buf) {
            let bad = Update {
                seq: 2,
                view_seq: v.seq,
                ops: bad_ops,
                cut_len: 2,
                cut_digest: 0,
                converged: true,
            };
            send(&mut s, &ServerMsg::Update(bad));
        }
        // Keep the socket open until the client is done.
        let _ = recv(&mut s, &mut buf);
    });
    format!("tcp://{addr}")
}

fn camera() -> cas_protocol::msg::Camera {
    plane_camera()
}

#[test]
fn a_bad_update_keeps_the_last_cut_and_the_client_reconnects_to_resume() {
    let children = [record(-0.5), record(0.5)].concat();
    let url = fake_server(
        ModelKind::Statistical,
        vec![DeltaOp::split(NodeId(3), children)],
    );
    let mut client = StreamClient::connect(&url, "test").expect("connect");
    client.open("fake").expect("open");
    let mut store = NodeStore::new();
    let synced = sync_store(&mut store, client.session().expect("session"));
    assert_eq!((synced.inserted, store.len()), (1, 1));
    // The split of an unknown node is refused; the stream drops the link to resume its cut,
    // and the fake server (gone by then) never answers again.
    let err = client
        .converge(&camera(), [64, 64], None, Duration::from_secs(2))
        .expect_err("no server to converge with");
    match &err {
        StreamError::Timeout { status, .. } => {
            assert!(status.starts_with("reconnecting"), "{err}")
        }
        other => panic!("{other}"),
    }
    // The session refused the op before changing anything: the drawn cut is still the root.
    let synced = sync_store(&mut store, client.session().expect("session"));
    assert_eq!((synced.inserted, synced.removed, store.len()), (0, 0, 1));
    assert!(store.slot_of(NodeId::ROOT).is_some());
}

#[test]
fn a_differential_model_without_dp_parameters_is_a_clear_error() {
    let url = fake_server(ModelKind::Differential, Vec::new());
    let mut client = StreamClient::connect(&url, "test").expect("connect");
    let err = client.open("fake").map(|_| ()).expect_err("must refuse");
    assert!(matches!(err, StreamError::Failed(_)), "{err}");
    assert!(err.to_string().contains("no DP codec parameters"), "{err}");
}

#[test]
fn a_malformed_address_fails_before_connecting() {
    let err = StreamClient::connect("http://nowhere", "test").map(|_| ());
    assert!(
        matches!(err, Err(StreamError::Link(LinkError::BadUrl(_)))),
        "{err:?}"
    );
}
