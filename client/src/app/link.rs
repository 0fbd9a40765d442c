//! A blocking TCP link to the streaming server for the desktop viewer and headless tools:
//! length-prefixed frames (`cas_protocol::frame`) carrying bincode messages. A reader thread
//! decodes server messages into a channel, so the UI thread never blocks on the socket and
//! headless code can wait with a timeout. Byte counters cover framing overhead.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::Duration;

use cas_protocol::frame;
use cas_protocol::msg::{ClientMsg, ServerMsg, decode_server, encode_client};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum LinkError {
    #[error("bad server address {0:?} (expected host:port or tcp://host:port)")]
    BadUrl(String),
    #[error("connecting to {addr}: {source}")]
    Connect {
        addr: String,
        source: std::io::Error,
    },
    #[error("socket: {0}")]
    Io(#[from] std::io::Error),
    #[error("encoding a message: {0}")]
    Encode(String),
    #[error("the server sent an undecodable frame: {0}")]
    Decode(String),
    #[error("the connection is closed")]
    Closed,
}

/// Bytes sent and received, framing included.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub bytes_in: AtomicU64,
    pub bytes_out: AtomicU64,
    pub messages_in: AtomicU64,
}

pub struct Link {
    stream: TcpStream,
    inbox: Receiver<Result<ServerMsg, LinkError>>,
    pub counters: Arc<LinkCounters>,
    pub addr: String,
}

/// `tcp://host:port` or `host:port` → `host:port`.
pub fn parse_tcp_url(url: &str) -> Result<String, LinkError> {
    let rest = url.strip_prefix("tcp://").unwrap_or(url);
    let rest = rest.trim_end_matches('/');
    if rest.contains("://") || !rest.contains(':') {
        return Err(LinkError::BadUrl(url.to_owned()));
    }
    Ok(rest.to_owned())
}

fn read_loop(
    mut stream: TcpStream,
    tx: std::sync::mpsc::Sender<Result<ServerMsg, LinkError>>,
    counters: Arc<LinkCounters>,
) {
    let mut buf = Vec::new();
    let mut chunk = vec![0u8; 64 * 1024];
    loop {
        match frame::parse(&buf) {
            Ok((payload, used)) => {
                let msg = decode_server(payload).map_err(|e| LinkError::Decode(e.to_string()));
                buf.drain(..used);
                counters.messages_in.fetch_add(1, Ordering::Relaxed);
                let failed = msg.is_err();
                if tx.send(msg).is_err() || failed {
                    return;
                }
                continue;
            }
            Err(frame::FrameError::Incomplete) => {}
            Err(e) => {
                let _ = tx.send(Err(LinkError::Decode(e.to_string())));
                return;
            }
        }
        match stream.read(&mut chunk) {
            Ok(0) => {
                let _ = tx.send(Err(LinkError::Closed));
                return;
            }
            Ok(n) => {
                counters.bytes_in.fetch_add(n as u64, Ordering::Relaxed);
                buf.extend_from_slice(&chunk[..n]);
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                let _ = tx.send(Err(LinkError::Io(e)));
                return;
            }
        }
    }
}

impl Link {
    pub fn connect(url: &str, timeout: Duration) -> Result<Self, LinkError> {
        let addr = parse_tcp_url(url)?;
        let sock = addr
            .to_socket_addrs()
            .map_err(|source| LinkError::Connect {
                addr: addr.clone(),
                source,
            })?
            .next()
            .ok_or_else(|| LinkError::BadUrl(url.to_owned()))?;
        let stream =
            TcpStream::connect_timeout(&sock, timeout).map_err(|source| LinkError::Connect {
                addr: addr.clone(),
                source,
            })?;
        stream.set_nodelay(true)?;
        let reader = stream.try_clone()?;
        let counters = Arc::new(LinkCounters::default());
        let (tx, inbox) = std::sync::mpsc::channel();
        let c = counters.clone();
        std::thread::Builder::new()
            .name("cas-link".into())
            .spawn(move || read_loop(reader, tx, c))?;
        Ok(Link {
            stream,
            inbox,
            counters,
            addr,
        })
    }

    pub fn send(&mut self, msg: &ClientMsg) -> Result<(), LinkError> {
        let payload = encode_client(msg).map_err(|e| LinkError::Encode(e.to_string()))?;
        let mut out = Vec::with_capacity(payload.len() + frame::PREFIX_BYTES);
        frame::write_frame(&payload, &mut out).map_err(|e| LinkError::Encode(e.to_string()))?;
        self.stream.write_all(&out)?;
        self.counters
            .bytes_out
            .fetch_add(out.len() as u64, Ordering::Relaxed);
        Ok(())
    }

    /// The next message, waiting at most `timeout`; `Ok(None)` on timeout.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<ServerMsg>, LinkError> {
        match self.inbox.recv_timeout(timeout) {
            Ok(m) => m.map(Some),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(LinkError::Closed),
        }
    }

    /// The next message if one is waiting.
    pub fn try_recv(&self) -> Result<Option<ServerMsg>, LinkError> {
        match self.inbox.try_recv() {
            Ok(m) => m.map(Some),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(LinkError::Closed),
        }
    }

    pub fn bytes_in(&self) -> u64 {
        self.counters.bytes_in.load(Ordering::Relaxed)
    }

    pub fn bytes_out(&self) -> u64 {
        self.counters.bytes_out.load(Ordering::Relaxed)
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        let _ = self.send(&ClientMsg::Bye);
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }
}
