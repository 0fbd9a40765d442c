//! The HTTP port's protections: strict headers (CSP and friends) on every response, the
//! WebSocket origin allow-list, and `/metrics` moved to a listener of its own.

mod net_common;

use std::net::SocketAddr;
use std::sync::Arc;

use cas_server::net::{self, Listeners, ServerState};
use net_common::{STEP, model_entry, test_limits};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::oneshot;
use tokio::time::timeout;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

struct Server {
    http: SocketAddr,
    metrics: Option<SocketAddr>,
    _stop: oneshot::Sender<()>,
}

async fn start(origins: &[&str], private_metrics: bool) -> Server {
    let mut state =
        ServerState::new("security", vec![model_entry()], test_limits(), None).expect("state");
    state.allowed_origins = origins.iter().map(|o| (*o).to_owned()).collect();
    let http = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let http_addr = http.local_addr().expect("addr");
    let metrics = match private_metrics {
        true => Some(TcpListener::bind("127.0.0.1:0").await.expect("bind")),
        false => None,
    };
    let metrics_addr = metrics.as_ref().map(|l| l.local_addr().expect("addr"));
    let (stop, stopped) = oneshot::channel::<()>();
    let listeners = Listeners {
        http: Some(http),
        metrics,
        ..Listeners::default()
    };
    tokio::spawn(net::run(listeners, Arc::new(state), async move {
        let _ = stopped.await;
    }));
    Server {
        http: http_addr,
        metrics: metrics_addr,
        _stop: stop,
    }
}

/// The raw response (status line, headers, body) of a GET.
async fn get(addr: SocketAddr, path: &str) -> String {
    let request = async {
        let mut stream = TcpStream::connect(addr).await.expect("connect");
        let head = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
        stream.write_all(head.as_bytes()).await.expect("write");
        let mut response = Vec::new();
        stream.read_to_end(&mut response).await.expect("read");
        String::from_utf8(response).expect("utf-8 response")
    };
    timeout(STEP, request).await.expect("answered in time")
}

fn status(response: &str) -> u16 {
    response
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("status line")
}

fn header<'a>(response: &'a str, name: &str) -> Option<&'a str> {
    let head = response.split("\r\n\r\n").next()?;
    head.lines().find_map(|line| {
        let (n, v) = line.split_once(':')?;
        n.eq_ignore_ascii_case(name).then(|| v.trim())
    })
}

/// Upgrades `/ws` with `origin` (or none); the HTTP status of the answer.
async fn upgrade_status(server: &Server, origin: Option<&str>) -> u16 {
    let mut request = format!("ws://{}/ws", server.http)
        .into_client_request()
        .expect("request");
    if let Some(origin) = origin {
        request
            .headers_mut()
            .insert("Origin", HeaderValue::from_str(origin).expect("header"));
    }
    match timeout(STEP, tokio_tungstenite::connect_async(request))
        .await
        .expect("answered in time")
    {
        Ok((_, response)) => response.status().as_u16(),
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => response.status().as_u16(),
        Err(e) => panic!("upgrade failed: {e}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_response_carries_strict_headers() {
    let server = start(&[], false).await;
    for path in ["/", "/healthz", "/metrics", "/missing.js"] {
        let response = get(server.http, path).await;
        let csp = header(&response, "content-security-policy").expect("CSP");
        assert!(
            csp.contains("script-src 'self' 'wasm-unsafe-eval'")
                && csp.contains("frame-ancestors 'none'")
                && !csp.contains("'unsafe-eval'"),
            "{path}: {csp}"
        );
        assert_eq!(header(&response, "x-content-type-options"), Some("nosniff"));
        assert_eq!(header(&response, "x-frame-options"), Some("DENY"));
        assert_eq!(header(&response, "referrer-policy"), Some("no-referrer"));
        // Plain HTTP: no HSTS (it would pin browsers to a TLS port that is not there).
        assert_eq!(header(&response, "strict-transport-security"), None);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_allowed_origins_open_the_websocket() {
    let open = start(&[], false).await;
    assert_eq!(
        upgrade_status(&open, Some("https://anywhere.example")).await,
        101
    );

    let server = start(
        &["https://viewer.example.org", "http://127.0.0.1:8080/"],
        false,
    )
    .await;
    assert_eq!(
        upgrade_status(&server, Some("https://viewer.example.org")).await,
        101
    );
    assert_eq!(
        upgrade_status(&server, Some("HTTPS://Viewer.Example.org/")).await,
        101
    );
    assert_eq!(
        upgrade_status(&server, Some("http://127.0.0.1:8080")).await,
        101
    );
    for refused in [
        "https://evil.example",
        "https://viewer.example.org:444",
        "http://viewer.example.org",
        "null",
    ] {
        assert_eq!(
            upgrade_status(&server, Some(refused)).await,
            403,
            "{refused}"
        );
    }
    // Native clients send no Origin: the list is a browser protection.
    assert_eq!(upgrade_status(&server, None).await, 101);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_can_move_to_a_listener_of_their_own() {
    let server = start(&[], true).await;
    let metrics = server.metrics.expect("metrics listener");
    assert_eq!(status(&get(server.http, "/metrics").await), 404);
    assert_eq!(status(&get(server.http, "/healthz").await), 200);
    let response = get(metrics, "/metrics").await;
    assert_eq!(status(&response), 200);
    assert!(response.contains("cas_sessions "), "{response}");
    assert_eq!(status(&get(metrics, "/healthz").await), 200);
    // The scraper's port serves nothing else.
    assert_eq!(status(&get(metrics, "/").await), 404);
    assert_eq!(status(&get(metrics, "/ws").await), 404);
}
