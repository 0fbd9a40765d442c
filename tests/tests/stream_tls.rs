//! TLS on both transports, end to end: an in-process server with a certificate from a test
//! CA, and the client library trusting only that CA (`--ca`). The bunny streams over `tls://`
//! and `wss://` with every Update checked against a shadow mirror; a certificate from another
//! CA, a name the certificate does not carry and a plain client on the TLS port are refused
//! with clear errors; a reload changes the certificate for new connections only and a failed
//! reload keeps the old one.

// Test helpers outside #[test] functions fail loudly too.
#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use cas_client::connection::{ConnError, Connection, TlsConnectError, Trust};
use cas_client::session::ClientSession;
use cas_protocol::msg::{ClientMsg, ServerMsg, Update, ViewMode, canonical_order};
use cas_server::cut::{CutMirror, ServedModel};
use cas_server::net::tls::{TlsError, TlsSource};
use cas_server::net::{Limits, ModelEntry, ServerState};
use common::{BUNNY, check_update, sequence, served, view};
use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};
use tokio::sync::oneshot;
use tokio::time::timeout;

const STEP: Duration = Duration::from_secs(20);

/// A CA that can sign server certificates.
struct TestCa {
    issuer: Issuer<'static, KeyPair>,
    pem: String,
}

impl TestCa {
    fn new(name: &str) -> Self {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.distinguished_name.push(DnType::CommonName, name);
        let key = KeyPair::generate().unwrap();
        let pem = params.self_signed(&key).unwrap().pem();
        Self {
            issuer: Issuer::new(params, key),
            pem,
        }
    }

    /// A server certificate for `names`, and its key, as PEM.
    fn server_cert(&self, names: &[&str]) -> (String, String) {
        let names: Vec<String> = names.iter().map(|n| (*n).to_owned()).collect();
        let params = CertificateParams::new(names).unwrap();
        let key = KeyPair::generate().unwrap();
        let cert = params.signed_by(&key, &self.issuer).unwrap();
        (cert.pem(), key.serialize_pem())
    }
}

/// The CA every client of this test binary trusts (the trust setting is per process).
struct Pki {
    trusted: TestCa,
    other: TestCa,
    dir: tempfile::TempDir,
}

fn pki() -> &'static Pki {
    static PKI: OnceLock<Pki> = OnceLock::new();
    PKI.get_or_init(|| {
        let pki = Pki {
            trusted: TestCa::new("cas test CA"),
            other: TestCa::new("someone else's CA"),
            dir: tempfile::tempdir().unwrap(),
        };
        let ca = pki.dir.path().join("ca.pem");
        std::fs::write(&ca, &pki.trusted.pem).unwrap();
        cas_client::connection::set_trust(&Trust::CaFile(ca)).unwrap();
        pki
    })
}

/// Writes a certificate and key into a fresh folder; returns their paths.
fn write_pair(dir: &Path, (cert, key): (String, String)) -> (PathBuf, PathBuf) {
    let (cert_path, key_path) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_path, cert).unwrap();
    std::fs::write(&key_path, key).unwrap();
    (cert_path, key_path)
}

struct Server {
    tcp: SocketAddr,
    http: SocketAddr,
    state: Arc<ServerState>,
    _stop: oneshot::Sender<()>,
}

async fn start(model: &Arc<ServedModel>, tls: TlsSource) -> Server {
    let limits = Limits {
        views_per_sec: 10_000.0,
        view_burst: 1_000.0,
        ..Limits::default()
    };
    let entries = vec![ModelEntry::shared(Arc::clone(model))];
    let mut state = ServerState::new("tls", entries, limits, None).unwrap();
    state.tls = Some(Arc::new(tls));
    let state = Arc::new(state);
    let (tcp, http, stop) = common::spawn_server(Arc::clone(&state)).await;
    Server {
        tcp,
        http,
        state,
        _stop: stop,
    }
}

async fn connect(url: &str) -> Result<Connection, ConnError> {
    timeout(STEP, Connection::connect(url)).await.unwrap()
}

async fn recv(conn: &mut Connection) -> ServerMsg {
    timeout(STEP, conn.recv()).await.unwrap().unwrap()
}

async fn recv_update(conn: &mut Connection) -> Update {
    match recv(conn).await {
        ServerMsg::Update(u) => u,
        other => panic!("expected an Update, got {other:?}"),
    }
}

/// Greets, opens the bunny and returns the connection with its session and shadow mirror.
async fn open(url: &str, served: &Arc<ServedModel>) -> (Connection, ClientSession, CutMirror) {
    let mut conn = connect(url).await.unwrap();
    conn.send(&ClientMsg::hello("tls")).await.unwrap();
    assert!(matches!(recv(&mut conn).await, ServerMsg::Welcome { .. }));
    conn.send(&ClientMsg::OpenModel {
        name: BUNNY.name.into(),
    })
    .await
    .unwrap();
    let ServerMsg::ModelInfo(info) = recv(&mut conn).await else {
        panic!("no ModelInfo")
    };
    let (shadow, expected_first) = CutMirror::new(Arc::clone(served));
    let mut session = ClientSession::new(info);
    let first = recv_update(&mut conn).await;
    assert_eq!(first, expected_first);
    session.apply(&first).unwrap();
    (conn, session, shadow)
}

/// Flies `frames` Views of the bunny's approach, checking every Update against the shadow.
async fn fly(
    conn: &mut Connection,
    session: &mut ClientSession,
    shadow: &mut CutMirror,
    served: &ServedModel,
    seq_start: u32,
    frames: u32,
) {
    for (i, camera) in sequence(&BUNNY, served, frames).into_iter().enumerate() {
        let v = view(seq_start + i as u32, camera, ViewMode::ViewDependent, None);
        conn.send(&ClientMsg::View(v)).await.unwrap();
        let update = recv_update(conn).await;
        let expected = shadow.apply_view(&v).unwrap();
        assert_eq!(canonical_order(&update).ops, canonical_order(&expected).ops);
        session.apply(&update).unwrap();
        check_update(shadow, session, &update, &v);
    }
}

fn handshake_error(result: Result<Connection, ConnError>) -> String {
    match result {
        Err(ConnError::Tls(e @ TlsConnectError::Handshake { .. })) => e.to_string(),
        Err(other) => panic!("expected a TLS handshake error, got {other}"),
        Ok(_) => panic!("expected a TLS handshake error, got a connection"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_bunny_streams_over_tls_and_wss_and_only_to_trusting_clients() {
    let Some(served) = served(&BUNNY) else {
        return;
    };
    let pki = pki();
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = write_pair(dir.path(), pki.trusted.server_cert(&["localhost"]));
    let server = start(&served, TlsSource::load(&cert, &key).unwrap()).await;

    for url in [
        format!("tls://localhost:{}", server.tcp.port()),
        format!("wss://localhost:{}/ws", server.http.port()),
    ] {
        let (mut conn, mut session, mut shadow) = open(&url, &served).await;
        fly(&mut conn, &mut session, &mut shadow, &served, 1, 6).await;
        assert!(session.cut_len() > 100, "{url}: cut {}", session.cut_len());
        conn.send(&ClientMsg::Bye).await.unwrap();
    }

    // The certificate names localhost, not the address.
    let by_address =
        handshake_error(connect(&format!("tls://127.0.0.1:{}", server.tcp.port())).await);
    assert!(by_address.contains("127.0.0.1"), "{by_address}");

    // A client speaking plain frames to the TLS port gets no session, and the server counts
    // the failed handshake.
    let failed_before = server.state.metrics.tls_handshakes_failed();
    let plain = connect(&format!("tcp://localhost:{}", server.tcp.port())).await;
    assert!(plain.is_err(), "a plain client got a connection");
    let deadline = tokio::time::Instant::now() + STEP;
    while server.state.metrics.tls_handshakes_failed() == failed_before {
        assert!(
            tokio::time::Instant::now() < deadline,
            "failure not counted"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(
        server
            .state
            .metrics
            .render()
            .contains("cas_tls_handshakes_failed_total")
    );
}

/// A GET over TLS to the HTTP port, trusting the test CA; the raw response.
async fn https_get(server: &Server, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut roots = rustls::RootCertStore::empty();
    use rustls::pki_types::pem::PemObject;
    let ca =
        rustls::pki_types::CertificateDer::from_pem_slice(pki().trusted.pem.as_bytes()).unwrap();
    roots.add(ca).unwrap();
    #[allow(deprecated)] // ring's provider, as the server and client use
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots)
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(Arc::new(config));
    let tcp = tokio::net::TcpStream::connect(server.http).await.unwrap();
    let name = rustls::pki_types::ServerName::try_from("localhost").unwrap();
    let mut tls = connector.connect(name, tcp).await.unwrap();
    let head = format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    tls.write_all(head.as_bytes()).await.unwrap();
    let mut response = Vec::new();
    // A peer that closes without close_notify is an error to rustls; the bytes are in.
    let _ = timeout(STEP, tls.read_to_end(&mut response)).await.unwrap();
    String::from_utf8(response).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_serves_the_page_with_hsts() {
    let Some(served) = served(&BUNNY) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = write_pair(dir.path(), pki().trusted.server_cert(&["localhost"]));
    let server = start(&served, TlsSource::load(&cert, &key).unwrap()).await;
    let response = https_get(&server, "/healthz").await;
    assert!(response.starts_with("HTTP/1.1 200"), "{response}");
    assert!(response.contains("\r\n\r\nok\n"), "{response}");
    let lower = response.to_ascii_lowercase();
    assert!(
        lower.contains("strict-transport-security: max-age=31536000"),
        "{response}"
    );
    assert!(lower.contains("content-security-policy:"), "{response}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_certificate_this_client_does_not_trust_is_refused_clearly() {
    let Some(served) = served(&BUNNY) else {
        return;
    };
    let pki = pki();
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = write_pair(dir.path(), pki.other.server_cert(&["localhost"]));
    let server = start(&served, TlsSource::load(&cert, &key).unwrap()).await;
    for url in [
        format!("tls://localhost:{}", server.tcp.port()),
        format!("wss://localhost:{}/ws", server.http.port()),
    ] {
        let message = handshake_error(connect(&url).await);
        assert!(message.contains("--ca"), "{url}: {message}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reload_changes_the_certificate_for_new_connections_only() {
    let Some(served) = served(&BUNNY) else {
        return;
    };
    let pki = pki();
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = write_pair(dir.path(), pki.trusted.server_cert(&["localhost"]));
    let source = TlsSource::load(&cert, &key).unwrap();
    let server = start(&served, source).await;
    let tls = server.state.tls.clone().unwrap();
    let url = format!("tls://localhost:{}", server.tcp.port());
    let (mut conn, mut session, mut shadow) = open(&url, &served).await;

    // A broken key file is refused and the certificate in use stays.
    std::fs::write(&key, "not a key").unwrap();
    assert!(matches!(tls.reload(), Err(TlsError::NoKey(_))));
    drop(open(&url, &served).await);

    // A certificate from a CA the clients do not trust: new connections fail, the session
    // accepted before goes on.
    write_pair(dir.path(), pki.other.server_cert(&["localhost"]));
    tls.reload().unwrap();
    handshake_error(connect(&url).await);
    fly(&mut conn, &mut session, &mut shadow, &served, 1, 4).await;
    conn.send(&ClientMsg::Bye).await.unwrap();
}

#[test]
fn unusable_certificate_files_are_named() {
    let pki = pki();
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = write_pair(dir.path(), pki.trusted.server_cert(&["localhost"]));
    let missing = dir.path().join("missing.pem");
    let error = TlsSource::load(&missing, &key).unwrap_err().to_string();
    assert!(error.contains("missing.pem"), "{error}");
    // A key that is not the certificate's.
    let (_, other_key) = pki.trusted.server_cert(&["localhost"]);
    std::fs::write(&key, other_key).unwrap();
    let error = TlsSource::load(&cert, &key).unwrap_err();
    assert!(matches!(error, TlsError::Unusable { .. }), "{error}");
    // The key given as the certificate.
    let error = TlsSource::load(&key, &key).unwrap_err();
    assert!(matches!(error, TlsError::NoCertificate(_)), "{error}");
    // A CA file without a certificate, for clients.
    let error = cas_client::connection::set_trust(&Trust::CaFile(key.clone()));
    assert!(error.unwrap_err().to_string().contains("key.pem"));
}
