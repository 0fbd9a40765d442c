//! Raw connections for the hostile cases: TCP sockets bound to an attacker's loopback address
//! (127.0.0.2, so the server's per-address limits tell the attacker from the legitimate
//! client on 127.0.0.1), the stream header and frames written by hand, and reads that stop at
//! a deadline.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::{Duration, Instant};

use anyhow::Context;
use cas_protocol::msg::{ClientMsg, encode_client};
use cas_protocol::stream_header;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

/// The attacker's source address: loopback, but not the legitimate client's.
pub const ATTACKER_IP: Ipv4Addr = Ipv4Addr::new(127, 0, 0, 2);

/// A third loopback address: a bystander that shares neither the attacker's address nor the
/// legitimate client's, for cases that check one address cannot lock out another.
pub const BYSTANDER_IP: Ipv4Addr = Ipv4Addr::new(127, 0, 0, 3);

/// A TCP connection from [`ATTACKER_IP`].
pub async fn connect(addr: SocketAddr) -> anyhow::Result<TcpStream> {
    connect_from(addr, ATTACKER_IP).await
}

/// A TCP connection from `source` (a loopback address).
pub async fn connect_from(addr: SocketAddr, source: Ipv4Addr) -> anyhow::Result<TcpStream> {
    let socket = TcpSocket::new_v4()?;
    socket.bind(SocketAddr::new(IpAddr::V4(source), 0))?;
    tokio::time::timeout(Duration::from_secs(5), socket.connect(addr))
        .await
        .context("connect timed out")?
        .with_context(|| format!("connecting to {addr}"))
}

/// `payload` with its 4-byte little-endian length prefix.
pub fn framed(payload: &[u8]) -> Vec<u8> {
    let mut out = (payload.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(payload);
    out
}

/// The stream header, then `msgs` framed.
pub fn session_bytes(msgs: &[ClientMsg]) -> anyhow::Result<Vec<u8>> {
    let mut out = stream_header::header().to_vec();
    for msg in msgs {
        out.extend(framed(&encode_client(msg)?));
    }
    Ok(out)
}

/// Hello (no token) and OpenModel of `model`.
pub fn open_bytes(model: &str) -> anyhow::Result<Vec<u8>> {
    session_bytes(&[
        ClientMsg::hello("attack"),
        ClientMsg::OpenModel {
            name: model.to_owned(),
        },
    ])
}

/// What a connection did with what it was sent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Reply {
    pub bytes: u64,
    /// The server closed the connection (EOF or reset) before the deadline.
    pub closed: bool,
}

/// Writes `bytes` (a write error counts as the server having closed) and reads until the
/// server closes or `wait` passes.
pub async fn send_and_read(stream: &mut TcpStream, bytes: &[u8], wait: Duration) -> Reply {
    if stream.write_all(bytes).await.is_err() {
        return Reply {
            bytes: 0,
            closed: true,
        };
    }
    read_until_close(stream, wait).await
}

/// Reads and discards until the server closes or `wait` passes.
pub async fn read_until_close<R: AsyncRead + Unpin>(stream: &mut R, wait: Duration) -> Reply {
    let deadline = Instant::now() + wait;
    let mut buf = vec![0u8; 64 << 10];
    let mut reply = Reply::default();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return reply;
        }
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => {
                reply.closed = true;
                return reply;
            }
            Ok(Ok(n)) => reply.bytes += n as u64,
            Err(_) => return reply,
        }
    }
}

/// A deterministic byte stream (SplitMix64), so every run sends the same garbage.
pub fn noise(seed: u64, len: usize) -> Vec<u8> {
    let mut state = seed;
    (0..len)
        .map(|_| {
            state = cas_protocol::msg::splitmix64(state);
            state as u8
        })
        .collect()
}

/// A plain HTTP/1.1 request's reply status, or `None` when the server closed without one.
pub async fn http_status(
    addr: SocketAddr,
    request: &[u8],
    wait: Duration,
) -> Option<(u16, String)> {
    let mut stream = connect(addr).await.ok()?;
    stream.write_all(request).await.ok()?;
    let deadline = Instant::now() + wait;
    let mut text = Vec::new();
    let mut buf = vec![0u8; 16 << 10];
    while text.len() < (1 << 20) {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(n)) if n > 0 => text.extend_from_slice(&buf[..n]),
            _ => break,
        }
    }
    let text = String::from_utf8_lossy(&text).into_owned();
    let status = text.split_whitespace().nth(1)?.parse().ok()?;
    Some((status, text))
}

/// Reads until `expected` HTTP responses (status lines) have arrived, the server closes, or
/// `wait` passes; returns how many arrived.
pub async fn count_http_responses(
    stream: &mut TcpStream,
    expected: usize,
    wait: Duration,
) -> usize {
    let deadline = Instant::now() + wait;
    let mut text = Vec::new();
    let mut buf = vec![0u8; 64 << 10];
    let count = |t: &[u8]| t.windows(9).filter(|w| w == b"HTTP/1.1 ").count();
    while count(&text) < expected {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(n)) if n > 0 => text.extend_from_slice(&buf[..n]),
            _ => break,
        }
    }
    count(&text)
}
