//! The cases against the HTTP port: static-file paths that climb out of the root, malformed
//! and pipelined requests, and WebSocket abuse on `/ws`.

use std::net::SocketAddr;
use std::time::Duration;

use cas_protocol::stream_header;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use super::super::raw;
use super::{Outcome, Target};

pub(super) async fn path_traversal(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let paths = [
        "/../../../../etc/passwd",
        "/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
        "/..%2f..%2f..%2fetc%2fpasswd",
        "//etc/passwd",
        "/static/../../../../etc/passwd",
        "/%252e%252e/etc/passwd",
        "/.%00./etc/passwd",
        "/\\..\\..\\etc\\passwd",
    ];
    let mut handled = 0;
    for path in paths {
        let request =
            format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
        match raw::http_status(http, request.as_bytes(), Duration::from_secs(3)).await {
            Some((status, body)) if status >= 400 && !body.contains("root:") => handled += 1,
            None => handled += 1,
            Some(_) => {}
        }
    }
    Ok(Outcome {
        tried: paths.len() as u64,
        handled,
        note: "handled: a 4xx without the file".into(),
    })
}

pub(super) async fn http_garbage(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let huge_header = format!(
        "GET / HTTP/1.1\r\nHost: localhost\r\nX-A: {}\r\n\r\n",
        "a".repeat(1 << 20)
    );
    let pipelined_count = t.n(1000);
    let pipelined = "GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n".repeat(pipelined_count);
    // Each must end (an answer then a close, or a close) within the wait, except the
    // pipelined requests, which a keep-alive connection answers one by one and holds open.
    let requests: Vec<(&str, Vec<u8>)> = vec![
        ("random bytes", raw::noise(7, 4096)),
        ("a request line without a path", b"GET\r\n\r\n".to_vec()),
        ("HTTP/9.9", b"GET / HTTP/9.9\r\nHost: x\r\n\r\n".to_vec()),
        ("a 1 MiB header", huge_header.into_bytes()),
        (
            "a body of 100 GB announced",
            b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999999\r\n\r\nabc".to_vec(),
        ),
        (
            "a broken chunked body",
            b"GET / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n".to_vec(),
        ),
    ];
    let tried = requests.len() as u64 + 1;
    let mut handled = 0;
    let mut hung = Vec::new();
    let wait = t.patience.min(Duration::from_secs(5));
    for (name, request) in requests {
        let mut s = raw::connect(http).await?;
        if raw::send_and_read(&mut s, &request, wait).await.closed {
            handled += 1;
        } else {
            hung.push(name);
        }
    }
    let mut s = raw::connect(http).await?;
    s.write_all(pipelined.as_bytes()).await?;
    let answers = raw::count_http_responses(&mut s, pipelined_count, wait).await;
    if answers == pipelined_count {
        handled += 1;
    } else {
        hung.push("pipelined requests");
    }
    Ok(Outcome {
        tried,
        handled,
        note: if hung.is_empty() {
            format!("each ended within the wait; {answers} pipelined requests answered")
        } else {
            format!("still open after the wait: {}", hung.join(", "))
        },
    })
}

/// A masked client WebSocket frame.
fn ws_frame(opcode: u8, fin: bool, payload: &[u8]) -> Vec<u8> {
    let mask = [0x37u8, 0xfa, 0x21, 0x3d];
    let mut out = vec![if fin { 0x80 } else { 0 } | opcode];
    match payload.len() {
        n if n < 126 => out.push(0x80 | n as u8),
        n if n <= 0xffff => {
            out.push(0x80 | 126);
            out.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            out.push(0x80 | 127);
            out.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    out.extend_from_slice(&mask);
    out.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    out
}

async fn ws_upgrade(addr: SocketAddr, origin: &str) -> anyhow::Result<(TcpStream, u16)> {
    let mut s = raw::connect(addr).await?;
    let request = format!(
        "GET /ws HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Origin: {origin}\r\n\r\n"
    );
    s.write_all(request.as_bytes()).await?;
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") && head.len() < 8192 {
        let n = tokio::time::timeout(Duration::from_secs(3), s.read(&mut byte)).await??;
        if n == 0 {
            break;
        }
        head.push(byte[0]);
    }
    let text = String::from_utf8_lossy(&head);
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    Ok((s, status))
}

pub(super) async fn websocket_abuse(t: &Target) -> anyhow::Result<Outcome> {
    let Some(http) = t.http else {
        return Ok(Outcome {
            note: "no HTTP address given".into(),
            ..Outcome::default()
        });
    };
    let header = stream_header::header();
    // (name, bytes, whether an answer without a close is right: pings get pongs).
    let cases: Vec<(&str, Vec<u8>, bool)> = vec![
        ("a text frame", ws_frame(1, true, b"hello as text"), false),
        (
            "a binary message declaring 1 TiB",
            {
                let mut f = vec![0x82, 0x80 | 127];
                f.extend_from_slice(&(1u64 << 40).to_be_bytes());
                f.extend_from_slice(&[1, 2, 3, 4]);
                f
            },
            false,
        ),
        (
            "a message over the frame limit",
            [
                ws_frame(2, true, &header),
                ws_frame(2, true, &vec![0u8; 20 << 20]),
            ]
            .concat(),
            false,
        ),
        (
            "garbage after the header",
            [
                ws_frame(2, true, &header),
                ws_frame(2, true, &raw::noise(3, 512)),
            ]
            .concat(),
            false,
        ),
        (
            "a ping flood",
            (0..t.n(5000))
                .flat_map(|_| ws_frame(9, true, b"p"))
                .collect(),
            true,
        ),
        ("an unknown opcode", ws_frame(0x3, true, b"?"), false),
        ("unframed garbage", raw::noise(11, 2048), false),
    ];
    let tried = cases.len() as u64 + 1;
    let mut handled = 0;
    let mut wrong = Vec::new();
    for (name, bytes, answer_ok) in cases {
        let (mut s, status) = ws_upgrade(http, "http://localhost").await?;
        if status != 101 {
            handled += 1;
            continue;
        }
        let reply =
            raw::send_and_read(&mut s, &bytes, t.patience.min(Duration::from_secs(5))).await;
        if reply.closed || (answer_ok && reply.bytes > 0) {
            handled += 1;
        } else {
            wrong.push(name);
        }
    }
    // An upgrade from a foreign origin: refused when the server has an allow-list.
    let (_, status) = ws_upgrade(http, "http://evil.example").await?;
    let mut note = format!("a foreign Origin got HTTP {status}");
    if !wrong.is_empty() {
        note += &format!("; neither closed nor answered: {}", wrong.join(", "));
    }
    if status == 403 {
        handled += 1;
    }
    Ok(Outcome {
        tried,
        handled,
        note,
    })
}
