//! The connect dialog's controller against scripted fake servers on loopback, with no window:
//! every kind of failure (bad address, refused, server Error in the handshake, an unknown node
//! in a Split, a model of the wrong kind, a garbage frame) becomes the error line the connect
//! bar draws — checked in egui's headless output — and a later connect to a good server
//! works. Waits are on messages (`pump` with a wait), the timeouts only guard failures.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use cas_protocol::NodeId;
use cas_protocol::frame;
use cas_protocol::msg::{
    ClientMsg, DeltaOp, ErrorCode, ModelInfo, ServerMsg, Update, cut_digest, decode_client,
    encode_server,
};
use cas_protocol::quant::ModelKind;

use super::*;
use crate::app::panels::connect_bar;
use crate::test_fixtures::{plane_camera, plane_info, plane_record};

const GUARD: Duration = Duration::from_secs(10);

fn info(kind: ModelKind) -> ModelInfo {
    plane_info("fake", kind, 7, 2, 10)
}

fn record(x: f32) -> Vec<u8> {
    plane_record(x)
}

/// One accepted client of a fake server.
struct Peer {
    stream: TcpStream,
    buf: Vec<u8>,
}

impl Peer {
    fn write_raw(&mut self, bytes: &[u8]) {
        self.stream.write_all(bytes).expect("write");
    }

    fn send(&mut self, msg: &ServerMsg) {
        let mut out = Vec::new();
        frame::write_frame(&encode_server(msg).expect("encode"), &mut out).expect("frame");
        self.write_raw(&out);
    }

    /// The next client message, or `None` once the client has closed.
    fn recv(&mut self) -> Option<ClientMsg> {
        loop {
            if let Ok((payload, used)) = frame::parse(&self.buf) {
                let msg = decode_client(payload).expect("decode");
                self.buf.drain(..used);
                return Some(msg);
            }
            let mut chunk = [0u8; 4096];
            match self.stream.read(&mut chunk) {
                Ok(0) | Err(_) => return None,
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
            }
        }
    }

    fn expect_hello(&mut self) {
        assert!(matches!(self.recv(), Some(ClientMsg::Hello { .. })));
    }

    fn welcome(&mut self) {
        let models = vec![ModelSummary {
            name: "fake".into(),
            kind: ModelKind::Statistical,
            nodes: 7,
            input_points: 10,
        }];
        self.send(&ServerMsg::Welcome {
            version: cas_protocol::msg::PROTOCOL_VERSION,
            server_name: "fake".into(),
            models,
            packed_updates: true,
        });
    }

    /// Answers OpenModel with ModelInfo of `kind` and, for statistical models, the root.
    fn serve_open(&mut self, kind: ModelKind) {
        assert!(matches!(self.recv(), Some(ClientMsg::OpenModel { .. })));
        self.send(&ServerMsg::ModelInfo(info(kind)));
        self.send(&ServerMsg::Update(Update {
            seq: 1,
            view_seq: 0,
            ops: vec![DeltaOp::Root {
                record: Some(record(0.0)),
            }],
            cut_len: 1,
            cut_digest: cut_digest([NodeId::ROOT]),
            converged: true,
        }));
    }

    /// Reads until the client closes (it may say Bye first).
    fn until_closed(&mut self) {
        while self.recv().is_some() {}
    }
}

/// A server for one client, running `script`; the URL to give the controller.
fn fake_server(script: impl FnOnce(&mut Peer) + Send + 'static) -> (String, JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    let thread = std::thread::spawn(move || {
        let (mut stream, _) = listener.accept().expect("accept");
        crate::connection::fake_server_headers(&mut stream);
        script(&mut Peer {
            stream,
            buf: Vec::new(),
        });
    });
    (format!("tcp://{addr}"), thread)
}

fn good_server() -> (String, JoinHandle<()>) {
    fake_server(|p| {
        p.expect_hello();
        p.welcome();
        p.serve_open(ModelKind::Statistical);
        p.until_closed();
    })
}

fn view() -> ViewRequest {
    ViewRequest {
        camera: plane_camera(),
        viewport_px: [64, 64],
        mode: ViewMode::ViewDependent,
        budget_bytes: None,
    }
}

/// Pumps (waiting on messages) until `done`; panics after [`GUARD`].
fn pump_until(ctl: &mut Controller, store: &mut NodeStore, done: impl Fn(&Controller) -> bool) {
    let deadline = Instant::now() + GUARD;
    while !done(ctl) {
        assert!(
            Instant::now() < deadline,
            "timed out; status {}",
            ctl.status
        );
        ctl.pump(Some(Duration::from_millis(200)), Some(store), Some(view()));
    }
}

/// Every text the connect bar draws, from one headless egui pass.
fn bar_texts(ctl: &mut Controller) -> Vec<String> {
    crate::test_fixtures::drawn_texts(|ui| {
        connect_bar(ctl, ui);
    })
}

fn shows(ctl: &mut Controller, needle: &str) -> bool {
    bar_texts(ctl).iter().any(|t| t.contains(needle))
}

/// Connects to a good server and opens its model: the store holds the root, no error.
fn connect_good(ctl: &mut Controller, store: &mut NodeStore) -> JoinHandle<()> {
    let (url, server) = good_server();
    ctl.address = url;
    ctl.connect_and_open("fake");
    pump_until(ctl, store, |c| {
        c.client().and_then(ViewerStream::session).is_some()
            && c.client().is_some_and(|c| c.totals.updates > 0)
    });
    assert_eq!(ctl.error, None);
    assert!(store.slot_of(NodeId::ROOT).is_some());
    server
}

#[test]
fn bad_address_and_refused_connect_are_shown_then_a_good_server_works() {
    let mut ctl = Controller::new("localhost");
    let mut store = NodeStore::new();
    ctl.connect();
    assert!(matches!(ctl.conn, Conn::Idle));
    let e = ctl.error.clone().expect("bad address error");
    assert!(e.contains("bad server address"), "{e}");
    assert!(shows(&mut ctl, "bad server address"));

    // A port nobody listens on: bound, then released.
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    ctl.address = format!("127.0.0.1:{port}");
    // A refused loopback connect may already have failed, and the link been dropped, inside
    // `connect`'s first pump; either way the error is what shows.
    ctl.connect();
    pump_until(&mut ctl, &mut store, |c| !c.is_connecting());
    assert!(!ctl.is_connected());
    let e = ctl.error.clone().expect("refused error");
    assert!(
        e.starts_with(&format!("connecting to 127.0.0.1:{port}")),
        "{e}"
    );
    assert!(shows(&mut ctl, "connecting to"));

    let server = connect_good(&mut ctl, &mut store);
    assert!(!shows(&mut ctl, "connecting to"));
    assert_eq!(ctl.models.len(), 1);
    ctl.conn = Conn::Idle;
    server.join().expect("server");
}

#[test]
fn the_token_field_goes_in_hello_and_a_refusal_is_shown() {
    let (tx, rx) = mpsc::channel();
    let (url, server) = fake_server(move |p| {
        if let Some(ClientMsg::Hello { token, .. }) = p.recv() {
            let _ = tx.send(token);
        }
        p.send(&ServerMsg::Error {
            code: ErrorCode::Unauthorized,
            message: "the access token expired 3 s ago".into(),
        });
    });
    let mut ctl = Controller::new(url);
    ctl.token = " cas1.a.b ".into();
    let mut store = NodeStore::new();
    ctl.connect();
    pump_until(&mut ctl, &mut store, |c| !c.is_connecting());
    assert_eq!(rx.recv_timeout(GUARD), Ok(Some("cas1.a.b".to_owned())));
    assert!(shows(&mut ctl, "expired 3 s ago"), "{:?}", ctl.error);
    assert!(matches!(ctl.conn, Conn::Idle));
    server.join().expect("server");
}

#[test]
fn a_server_error_in_the_handshake_is_shown() {
    let (url, server) = fake_server(|p| {
        p.expect_hello();
        p.send(&ServerMsg::Error {
            code: ErrorCode::BadVersion,
            message: "protocol 9 only".into(),
        });
    });
    let mut ctl = Controller::new(url);
    let mut store = NodeStore::new();
    ctl.connect();
    pump_until(&mut ctl, &mut store, |c| !c.is_connecting());
    assert!(shows(&mut ctl, "protocol 9 only"), "{:?}", ctl.error);
    assert!(matches!(ctl.conn, Conn::Idle));
    server.join().expect("server");
}

#[test]
fn an_unknown_node_keeps_the_last_cut_on_screen_and_reconnect_works() {
    let (url, server) = fake_server(|p| {
        p.expect_hello();
        p.welcome();
        p.serve_open(ModelKind::Statistical);
        let Some(ClientMsg::View(v)) = p.recv() else {
            panic!("no View")
        };
        p.send(&ServerMsg::Update(Update {
            seq: 2,
            view_seq: v.seq,
            ops: vec![DeltaOp::split(
                NodeId(3),
                [record(-0.5), record(0.5)].concat(),
            )],
            cut_len: 2,
            cut_digest: 0,
            converged: true,
        }));
        p.until_closed();
    });
    let mut ctl = Controller::new(url);
    let mut store = NodeStore::new();
    ctl.connect_and_open("fake");
    pump_until(&mut ctl, &mut store, |c| c.error.is_some());
    let e = ctl.error.clone().unwrap_or_default();
    assert!(e.starts_with("bad update"), "{e}");
    assert!(shows(&mut ctl, "bad update"));
    assert!(shows(&mut ctl, "the last cut stays on screen"));
    // The stream reconnects by itself (to a server that is gone now) to resume the cut.
    assert!(ctl.status.contains("reconnecting"), "{}", ctl.status);
    assert_eq!(store.len(), 1);
    assert!(store.slot_of(NodeId::ROOT).is_some());
    server.join().expect("server");

    let server = connect_good(&mut ctl, &mut store);
    assert!(!shows(&mut ctl, "bad update"));
    ctl.conn = Conn::Idle;
    server.join().expect("server");
}

#[test]
fn a_differential_model_that_cannot_decode_is_refused_visibly() {
    let (url, server) = fake_server(|p| {
        p.expect_hello();
        p.welcome();
        p.serve_open(ModelKind::Differential);
        p.until_closed();
    });
    let mut ctl = Controller::new(url);
    let mut store = NodeStore::new();
    ctl.connect_and_open("fake");
    pump_until(&mut ctl, &mut store, |c| c.error.is_some());
    assert!(shows(&mut ctl, "cannot decode nodes"), "{:?}", ctl.error);
    assert_eq!(store.len(), 0);
    server.join().expect("server");
    let server = connect_good(&mut ctl, &mut store);
    ctl.conn = Conn::Idle;
    server.join().expect("server");
}

#[test]
fn a_garbage_frame_is_shown_as_undecodable() {
    let (url, server) = fake_server(|p| {
        p.expect_hello();
        p.welcome();
        assert!(matches!(p.recv(), Some(ClientMsg::OpenModel { .. })));
        let mut out = Vec::new();
        frame::write_frame(&[0xff; 9], &mut out).expect("frame");
        p.write_raw(&out);
        p.until_closed();
    });
    let mut ctl = Controller::new(url);
    let mut store = NodeStore::new();
    ctl.connect_and_open("fake");
    pump_until(&mut ctl, &mut store, |c| c.error.is_some());
    assert!(shows(&mut ctl, "undecodable"), "{:?}", ctl.error);
    assert!(ctl.status.contains("reconnecting"), "{}", ctl.status);
    server.join().expect("server");
}

#[test]
fn connecting_never_blocks_and_cancel_closes_the_socket() {
    let (hello_tx, hello_rx) = mpsc::channel();
    let (url, server) = fake_server(move |p| {
        p.expect_hello();
        let _ = hello_tx.send(());
        // No Welcome: the client must give up by itself when cancelled.
        p.until_closed();
    });
    let mut ctl = Controller::new(url);
    let mut store = NodeStore::new();
    ctl.connect();
    hello_rx
        .recv_timeout(GUARD)
        .expect("Hello reached the server");
    // A UI frame: returns at once, still connecting.
    assert_eq!(
        ctl.pump(None, Some(&mut store), Some(view())),
        Pumped::default()
    );
    assert!(ctl.is_connecting());
    assert!(shows(&mut ctl, "cancel"));
    ctl.cancel();
    assert!(matches!(ctl.conn, Conn::Idle));
    assert_eq!(ctl.status, "connect cancelled");
    assert!(shows(&mut ctl, "connect"));
    // The server sees the connection end (joined only once it has).
    server.join().expect("server");
}
