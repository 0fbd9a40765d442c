//! Faults at the byte level (garbage, oversize prefix, truncated and half-sent frames, a peer
//! vanishing mid-update), each over TCP and WebSocket where the transport allows it, with two
//! healthy clients, one per transport, refining at the same time and checking the digest of
//! every Update they receive (issue "Bad input and faults").

mod net_common;

use std::time::Duration;

use cas_protocol::msg::{ClientMsg, ErrorCode};
use net_common::{Client, HealthyPair, Kind, STEP, TestServer, orbit_view, test_limits};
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

/// The same deadline on WebSocket: a binary message whose frame is trickled a byte at a
/// time (after a real upgrade) is dropped at the frame timeout, not the idle timeout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slowloris_trickled_websocket_message_is_dropped_after_the_frame_timeout() {
    let frame_timeout = Duration::from_millis(300);
    let limits = cas_server::net::Limits {
        frame_timeout,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let mut stream = tokio::net::TcpStream::connect(server.http)
        .await
        .expect("connect");
    let request = format!(
        "GET /ws HTTP/1.1\r\nHost: {}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n",
        server.http
    );
    stream.write_all(request.as_bytes()).await.expect("write");
    let mut head = Vec::new();
    while !head.ends_with(b"\r\n\r\n") {
        let mut byte = [0u8; 1];
        timeout(STEP, stream.read_exact(&mut byte))
            .await
            .expect("101 in time")
            .expect("read");
        head.push(byte[0]);
    }
    let head = String::from_utf8_lossy(&head);
    assert!(head.starts_with("HTTP/1.1 101"), "{head}");
    // RFC 6455's example key gives this accept value.
    assert!(head.contains("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="), "{head}");
    // A masked binary frame announcing 1000 bytes, then its payload a byte every 50 ms.
    let started = Instant::now();
    stream
        .write_all(&[0x82, 0x80 | 126, 0x03, 0xe8, 1, 2, 3, 4])
        .await
        .expect("frame header");
    let mut closed_at = None;
    for _ in 0..100 {
        tokio::time::sleep(Duration::from_millis(50)).await;
        if stream.write_all(&[0]).await.is_err() {
            closed_at = Some(started.elapsed());
            break;
        }
    }
    let closed_at = closed_at.unwrap_or_else(|| started.elapsed());
    assert!(
        closed_at < Duration::from_secs(4),
        "trickle kept the message open for {closed_at:?}"
    );
    healthy.finish().await;
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slowloris_half_sent_http_request_is_dropped_on_the_http_port() {
    let frame_timeout = Duration::from_millis(300);
    let limits = cas_server::net::Limits {
        frame_timeout,
        ..test_limits()
    };
    let server = TestServer::start(limits).await;
    let healthy = HealthyPair::start(&server).await;
    let mut stream = tokio::net::TcpStream::connect(server.http)
        .await
        .expect("connect");
    let started = Instant::now();
    stream
        .write_all(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: web")
        .await
        .expect("write");
    let mut rest = Vec::new();
    // The server gives up on the headers and closes; reading to the end proves it.
    let closed = timeout(STEP, stream.read_to_end(&mut rest)).await;
    assert!(closed.is_ok(), "half-sent request kept the connection open");
    assert!(started.elapsed() >= Duration::from_millis(250));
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
        client
            .exchange_headers(cas_protocol::stream_header::header())
            .await;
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
