//! Raw TCP transport: length-prefixed frames (`cas_protocol::frame`) read into a growable
//! buffer and parsed with `check`/`parse`, so an oversize prefix is refused after 4 bytes and a
//! frame left half-sent is dropped after `Limits::frame_timeout` (slowloris). The stream
//! header comes first, unframed. With `serve --tls-cert` the same frames travel inside TLS
//! (`tls://`).

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use bytes::{Buf, BytesMut};
use cas_protocol::frame::{self, FrameError, InvalidFrame};
use cas_protocol::msg::{ClientMsg, ServerMsg, decode_client, encode_server};
use cas_protocol::stream_header::HEADER_BYTES;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::time::{Instant, timeout, timeout_at};

use super::ServerState;
use super::session;
use super::transport::{RecvError, SendError, Transport};

/// How long, and how many bytes, a closing connection drains before it is dropped.
pub(crate) const LINGER: Duration = Duration::from_millis(500);
const LINGER_MAX_BYTES: usize = 4 << 20;

/// Read chunk reserved ahead of each socket read.
const READ_CHUNK_BYTES: usize = 8 * 1024;

/// One framed connection: a TCP stream, or TLS over one.
#[derive(Debug)]
pub struct Connection<S = TcpStream> {
    stream: S,
    buffer: BytesMut,
    max_frame_bytes: usize,
    frame_timeout: Duration,
    write_timeout: Duration,
    /// When the first byte of the frame now in the buffer arrived.
    partial_since: Option<Instant>,
}

impl<S: AsyncRead + AsyncWrite + Unpin + Send> Connection<S> {
    pub fn new(stream: S, limits: &super::Limits) -> Self {
        Self {
            stream,
            buffer: BytesMut::with_capacity(READ_CHUNK_BYTES),
            max_frame_bytes: limits.max_frame_bytes,
            frame_timeout: limits.frame_timeout,
            write_timeout: limits.write_timeout,
            partial_since: None,
        }
    }

    /// The next complete frame's message. Cancel-safe: all progress lives in `self`.
    pub async fn read_frame(&mut self) -> Result<Option<(ClientMsg, usize)>, RecvError> {
        loop {
            match frame::parse_with_limit(&self.buffer, self.max_frame_bytes) {
                Ok((payload, used)) => {
                    let decoded = decode_client(payload);
                    self.buffer.advance(used);
                    self.partial_since = (!self.buffer.is_empty()).then(Instant::now);
                    return Ok(Some((decoded?, used)));
                }
                Err(FrameError::Incomplete) => {}
                Err(FrameError::Invalid(InvalidFrame::Empty)) => return Err(RecvError::EmptyFrame),
                Err(FrameError::Invalid(InvalidFrame::TooLarge { len, max })) => {
                    return Err(RecvError::TooLarge { len, max });
                }
            }
            self.buffer.reserve(READ_CHUNK_BYTES);
            let read = match self.partial_since {
                Some(since) => timeout_at(
                    since + self.frame_timeout,
                    self.stream.read_buf(&mut self.buffer),
                )
                .await
                .map_err(|_| RecvError::FrameTimeout)??,
                None => self.stream.read_buf(&mut self.buffer).await?,
            };
            if read == 0 {
                return if self.buffer.is_empty() {
                    Ok(None)
                } else {
                    Err(RecvError::TruncatedFrame)
                };
            }
            if self.partial_since.is_none() {
                self.partial_since = Some(Instant::now());
            }
        }
    }

    /// Encodes, frames and writes one message.
    pub async fn write_frame(&mut self, msg: &ServerMsg) -> Result<usize, SendError> {
        self.write_payload(&encode_server(msg)?).await
    }

    /// Frames and writes one encoded message.
    pub async fn write_payload(&mut self, payload: &[u8]) -> Result<usize, SendError> {
        let mut bytes = Vec::new();
        frame::write_frame(payload, &mut bytes)
            .map_err(|e| SendError::Io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
        timeout(self.write_timeout, self.stream.write_all(&bytes))
            .await
            .map_err(|_| SendError::Timeout)??;
        Ok(bytes.len())
    }
}

impl<S: AsyncRead + AsyncWrite + Unpin + Send> Transport for Connection<S> {
    async fn recv_header(&mut self) -> Result<Option<(Vec<u8>, usize)>, RecvError> {
        while self.buffer.len() < HEADER_BYTES {
            self.buffer.reserve(READ_CHUNK_BYTES);
            if self.stream.read_buf(&mut self.buffer).await? == 0 {
                return if self.buffer.is_empty() {
                    Ok(None)
                } else {
                    Err(RecvError::TruncatedFrame)
                };
            }
        }
        // Whatever follows (a Hello sent in the same write) stays buffered for `recv`.
        Ok(Some((
            self.buffer.split_to(HEADER_BYTES).to_vec(),
            HEADER_BYTES,
        )))
    }

    async fn send_header(&mut self, header: [u8; HEADER_BYTES]) -> Result<usize, SendError> {
        timeout(self.write_timeout, self.stream.write_all(&header))
            .await
            .map_err(|_| SendError::Timeout)??;
        Ok(header.len())
    }

    async fn recv(&mut self) -> Result<Option<(ClientMsg, usize)>, RecvError> {
        self.read_frame().await
    }

    async fn send_payload(&mut self, payload: Vec<u8>) -> Result<usize, SendError> {
        self.write_payload(&payload).await
    }

    async fn close(&mut self) {
        let _ = timeout(self.write_timeout, self.stream.shutdown()).await;
        // Lingering close: if unread client bytes were still queued when the socket is
        // dropped, the kernel would answer with a reset and the client could lose the Error
        // just sent. Drain briefly (bounded in time and bytes) until the client closes too.
        let mut sink = [0u8; 4096];
        let mut drained = 0usize;
        let _ = timeout(LINGER, async {
            while drained < LINGER_MAX_BYTES {
                match self.stream.read(&mut sink).await {
                    Ok(0) | Err(_) => break,
                    Ok(n) => drained += n,
                }
            }
        })
        .await;
    }
}

/// Accepts TCP clients until `shutdown` flips, one session task each.
pub(crate) async fn accept_loop(
    listener: TcpListener,
    state: Arc<ServerState>,
    mut shutdown: watch::Receiver<bool>,
) {
    loop {
        let accepted = tokio::select! {
            () = super::stopped(&mut shutdown) => break,
            accepted = listener.accept() => accepted,
        };
        match accepted {
            Ok((stream, peer)) => spawn_session(stream, peer, &state, &shutdown),
            Err(e) => {
                // Out of descriptors and the like: back off instead of spinning.
                tracing::warn!("tcp accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
    tracing::debug!("tcp listener stopped");
}

fn spawn_session(
    stream: TcpStream,
    peer: SocketAddr,
    state: &Arc<ServerState>,
    shutdown: &watch::Receiver<bool>,
) {
    let _ = stream.set_nodelay(true);
    let state = Arc::clone(state);
    let shutdown = shutdown.clone();
    tokio::spawn(async move {
        let Some(slot) = session::handshake_slot(&state, peer) else {
            return;
        };
        match &state.tls {
            None => {
                let connection = Connection::new(stream, &state.limits);
                session::serve_admitted(connection, slot, state, shutdown, peer, "tcp").await;
            }
            Some(tls) => {
                let Some(stream) = super::tls::accept(tls.tcp(), stream, &state, peer).await else {
                    return;
                };
                let connection = Connection::new(stream, &state.limits);
                session::serve_admitted(connection, slot, state, shutdown, peer, "tls").await;
            }
        }
    });
}
