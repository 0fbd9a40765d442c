//! The HTTP side and the process: `/healthz`, `/metrics` (Prometheus text with the numbers the
//! traffic produced), the placeholder page and static files, and graceful shutdown telling every
//! client Bye over both transports.

mod net_common;

use std::net::SocketAddr;
use std::time::Duration;

use cas_protocol::msg::{ClientMsg, ErrorCode, ServerMsg};
use net_common::{Client, HealthyPair, Kind, STEP, TestServer, orbit_view, test_limits};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::timeout;

/// A plain HTTP/1.1 GET; returns (status code, body).
async fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    let request = async {
        let mut stream = TcpStream::connect(addr).await.expect("connect");
        let head = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
        stream.write_all(head.as_bytes()).await.expect("write");
        let mut response = Vec::new();
        stream.read_to_end(&mut response).await.expect("read");
        String::from_utf8(response).expect("utf-8 response")
    };
    let response = timeout(STEP, request).await.expect("http answered in time");
    let status = response
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("status line");
    let body = response
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_owned())
        .unwrap_or_default();
    (status, body)
}

/// The value of an unlabelled or labelled sample line, e.g. `cas_sessions` or
/// `cas_errors_total{code="bad_view"}`.
fn sample(text: &str, name: &str) -> f64 {
    text.lines()
        .find_map(|line| line.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or_else(|| panic!("no sample {name} in\n{text}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn healthz_and_metrics_report_the_traffic() {
    let server = TestServer::start(test_limits()).await;
    let (status, body) = get(server.http, "/healthz").await;
    assert_eq!(status, 200);
    assert!(
        body.starts_with("ok\n") && body.contains("models 1\n"),
        "{body}"
    );

    let healthy = HealthyPair::start(&server).await;
    let mut client = Client::tcp(server.tcp).await;
    let (info, _) = client.open().await;
    let mut bad = orbit_view(&info, 1, 1, 2.0);
    bad.viewport_px = [0, 0];
    client.send(&ClientMsg::View(bad)).await;
    client.expect_error(ErrorCode::BadView).await;

    let (status, text) = get(server.http, "/metrics").await;
    assert_eq!(status, 200);
    assert_eq!(sample(&text, "cas_sessions"), 3.0);
    assert_eq!(sample(&text, "cas_errors_total{code=\"bad_view\"}"), 1.0);
    assert_eq!(
        sample(&text, "cas_errors_total{code=\"too_many_clients\"}"),
        0.0
    );
    assert!(sample(&text, "cas_updates_total") >= 3.0);
    assert!(sample(&text, "cas_bytes_sent_total") > 1000.0);
    assert!(sample(&text, "cas_bytes_received_total") > 0.0);
    for family in [
        "cas_sessions gauge",
        "cas_update_seconds histogram",
        "cas_errors_total counter",
    ] {
        assert!(
            text.contains(&format!("# TYPE {family}\n")),
            "{family} missing"
        );
    }
    // Histogram buckets are cumulative and end with +Inf = count.
    let buckets: Vec<f64> = text
        .lines()
        .filter(|l| l.starts_with("cas_update_seconds_bucket"))
        .filter_map(|l| l.rsplit(' ').next()?.parse().ok())
        .collect();
    assert!(
        buckets.len() > 5 && buckets.windows(2).all(|w| w[0] <= w[1]),
        "{buckets:?}"
    );
    assert_eq!(
        buckets.last().copied(),
        Some(sample(&text, "cas_update_seconds_count"))
    );

    drop(client);
    healthy.finish().await;
    server.wait_sessions(0).await;
    let (_, text) = get(server.http, "/metrics").await;
    assert_eq!(sample(&text, "cas_sessions"), 0.0);
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn index_is_a_placeholder_or_the_static_directory() {
    let server = TestServer::start(test_limits()).await;
    let (status, body) = get(server.http, "/").await;
    assert_eq!(status, 200);
    assert!(body.contains("/ws") && body.contains("--static"), "{body}");
    assert_eq!(get(server.http, "/no-such-file.js").await.0, 404);
    server.shutdown().await;

    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("index.html"), "<p>web client here</p>").expect("write");
    std::fs::write(dir.path().join("app.js"), "console.log(1)").expect("write");
    let server = TestServer::start_with(test_limits(), Some(dir.path().to_path_buf())).await;
    let (status, body) = get(server.http, "/").await;
    assert_eq!((status, body.as_str()), (200, "<p>web client here</p>"));
    assert_eq!(
        get(server.http, "/app.js").await,
        (200, "console.log(1)".to_owned())
    );
    // The API routes still win over the directory.
    assert_eq!(get(server.http, "/healthz").await.0, 200);
    assert_eq!(get(server.http, "/../Cargo.toml").await.0 / 100, 4);
    server.shutdown().await;
}

/// `--static` serves what is inside its directory, symlinks included, and nothing a symlink
/// leads to outside it (a file, a directory, or a directory's index).
#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn static_files_never_leave_the_root_through_a_link() {
    use std::os::unix::fs::symlink;
    let outside = tempfile::tempdir().expect("tempdir");
    std::fs::write(outside.path().join("secret.txt"), "secret").expect("write");
    std::fs::create_dir(outside.path().join("dir")).expect("mkdir");
    std::fs::write(outside.path().join("dir/index.html"), "secret index").expect("write");
    let root = tempfile::tempdir().expect("tempdir");
    std::fs::write(root.path().join("app.js"), "ok").expect("write");
    std::fs::create_dir(root.path().join("sub")).expect("mkdir");
    symlink(root.path().join("app.js"), root.path().join("alias.js")).expect("link");
    symlink(
        outside.path().join("secret.txt"),
        root.path().join("secret.txt"),
    )
    .expect("link");
    symlink(outside.path().join("dir"), root.path().join("away")).expect("link");
    symlink(
        outside.path().join("dir/index.html"),
        root.path().join("sub/index.html"),
    )
    .expect("link");
    let server = TestServer::start_with(test_limits(), Some(root.path().to_path_buf())).await;
    assert_eq!(get(server.http, "/app.js").await, (200, "ok".to_owned()));
    assert_eq!(
        get(server.http, "/alias.js").await,
        (200, "ok".to_owned()),
        "inside: served"
    );
    for path in [
        "/secret.txt",
        "/%73ecret.txt",
        "/away/index.html",
        "/away/",
        "/sub/",
        "/sub/index.html",
    ] {
        let (status, body) = get(server.http, path).await;
        assert_eq!(status, 404, "{path}: {body}");
        assert!(!body.contains("secret"), "{path}: {body}");
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_shutdown_says_bye_and_stops_accepting() {
    let server = TestServer::start(test_limits()).await;
    let mut clients = Vec::new();
    for kind in [Kind::Tcp, Kind::Ws, Kind::Tcp, Kind::Ws] {
        let mut client = Client::connect(&server, kind).await;
        let (info, mut tracker) = client.open().await;
        client
            .send(&ClientMsg::View(orbit_view(&info, 1, 1, 2.0)))
            .await;
        tracker.apply(&client.expect_update().await);
        clients.push(client);
    }
    let (tcp, http) = (server.tcp, server.http);
    let started = tokio::time::Instant::now();
    let shutdown = tokio::spawn(server.shutdown());
    for client in &mut clients {
        assert_eq!(client.recv().await, Some(ServerMsg::Bye));
        client.expect_closed().await;
    }
    timeout(STEP, shutdown)
        .await
        .expect("shutdown in time")
        .expect("shutdown task");
    // Sessions ended themselves, so shutdown did not wait out the grace period.
    assert!(started.elapsed() < test_limits().shutdown_grace + Duration::from_secs(1));
    assert!(
        TcpStream::connect(tcp).await.is_err(),
        "tcp still accepting"
    );
    assert!(
        TcpStream::connect(http).await.is_err(),
        "http still accepting"
    );
}
