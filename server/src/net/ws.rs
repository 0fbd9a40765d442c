//! WebSocket transport: one binary message per protocol payload (the stream header first), no
//! length prefix. The upgrade is done here rather than by axum's extractor so that the
//! socket's bytes pass through a [`Progress`] tracker: a message whose first byte arrived more
//! than `Limits::frame_timeout` ago and that is still incomplete closes the connection, as a
//! half-sent TCP frame does (a message trickled a byte at a time would otherwise hold its
//! buffer until the idle timeout). The message size limit is enforced by the WebSocket layer
//! and again here.

use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use cas_protocol::msg::{ClientMsg, decode_client};
use cas_protocol::stream_header::HEADER_BYTES;
use futures_util::{SinkExt, StreamExt};
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::{Instant, timeout};
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::{Role, WebSocketConfig};

use super::transport::{RecvError, SendError, Transport};

/// When the bytes of a message not yet complete started arriving; shared by the socket
/// wrapper (which sets it) and the transport (which clears it at each complete message).
#[derive(Debug, Default)]
pub(crate) struct Progress(Mutex<Option<Instant>>);

impl Progress {
    fn bytes_arrived(&self) {
        let mut since = self.0.lock().unwrap_or_else(|e| e.into_inner());
        since.get_or_insert_with(Instant::now);
    }

    fn message_complete(&self) {
        *self.0.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }

    fn partial_since(&self) -> Option<Instant> {
        *self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The upgraded connection, noting in [`Progress`] every read that brought bytes.
pub(crate) struct ProgressIo<S> {
    inner: S,
    progress: Arc<Progress>,
}

impl<S: AsyncRead + Unpin> AsyncRead for ProgressIo<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        let polled = Pin::new(&mut this.inner).poll_read(cx, buf);
        if matches!(polled, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            this.progress.bytes_arrived();
        }
        polled
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for ProgressIo<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

type Upgraded = ProgressIo<TokioIo<hyper::upgrade::Upgraded>>;

/// Checks an upgrade request (RFC 6455 §4.2.1) and returns its `Sec-WebSocket-Key`, or the
/// response that refuses it.
pub(crate) fn upgrade_key(headers: &HeaderMap) -> Result<Vec<u8>, Response> {
    let has_token = |name: header::HeaderName, token: &str| {
        headers.get_all(name).iter().any(|v| {
            v.to_str()
                .is_ok_and(|v| v.split(',').any(|t| t.trim().eq_ignore_ascii_case(token)))
        })
    };
    if !has_token(header::UPGRADE, "websocket") || !has_token(header::CONNECTION, "upgrade") {
        return Err((StatusCode::BAD_REQUEST, "/ws takes a WebSocket upgrade\n").into_response());
    }
    if headers
        .get(header::SEC_WEBSOCKET_VERSION)
        .map(HeaderValue::as_bytes)
        != Some(b"13")
    {
        let mut refusal =
            (StatusCode::UPGRADE_REQUIRED, "WebSocket version 13 only\n").into_response();
        refusal.headers_mut().insert(
            header::SEC_WEBSOCKET_VERSION,
            HeaderValue::from_static("13"),
        );
        return Err(refusal);
    }
    match headers.get(header::SEC_WEBSOCKET_KEY) {
        Some(key) if !key.is_empty() => Ok(key.as_bytes().to_vec()),
        _ => Err((StatusCode::BAD_REQUEST, "no Sec-WebSocket-Key\n").into_response()),
    }
}

/// The 101 answer to an upgrade with `key`.
pub(crate) fn switching_protocols(key: &[u8]) -> Response {
    let accept = tokio_tungstenite::tungstenite::handshake::derive_accept_key(key);
    let mut response = StatusCode::SWITCHING_PROTOCOLS.into_response();
    let headers = response.headers_mut();
    headers.insert(header::UPGRADE, HeaderValue::from_static("websocket"));
    headers.insert(header::CONNECTION, HeaderValue::from_static("upgrade"));
    if let Ok(value) = HeaderValue::from_str(&accept) {
        headers.insert(header::SEC_WEBSOCKET_ACCEPT, value);
    }
    response
}

pub(crate) struct WsTransport {
    socket: WebSocketStream<Upgraded>,
    progress: Arc<Progress>,
    max_frame_bytes: usize,
    frame_timeout: Duration,
    write_timeout: Duration,
}

impl WsTransport {
    /// The WebSocket over a connection hyper has upgraded (the 101 already sent).
    pub(crate) async fn new(upgraded: hyper::upgrade::Upgraded, limits: &super::Limits) -> Self {
        let progress = Arc::new(Progress::default());
        let io = ProgressIo {
            inner: TokioIo::new(upgraded),
            progress: Arc::clone(&progress),
        };
        let config = WebSocketConfig::default()
            .max_message_size(Some(limits.max_frame_bytes))
            .max_frame_size(Some(limits.max_frame_bytes));
        let socket = WebSocketStream::from_raw_socket(io, Role::Server, Some(config)).await;
        Self {
            socket,
            progress,
            max_frame_bytes: limits.max_frame_bytes,
            frame_timeout: limits.frame_timeout,
            write_timeout: limits.write_timeout,
        }
    }
}

/// Header bytes of an unmasked (server → client) binary frame carrying `len` bytes.
fn server_frame_header_bytes(len: usize) -> usize {
    match len {
        0..=125 => 2,
        126..=65_535 => 4,
        _ => 10,
    }
}

impl WsTransport {
    /// The next message, or `FrameTimeout` once a message has been arriving for longer than
    /// the frame timeout. Cancel-safe: a partial message stays in the WebSocket's buffer.
    async fn next_message(&mut self) -> Result<Option<Message>, RecvError> {
        // Looked at a few times per frame timeout: the deadline starts with bytes that may
        // arrive while this waits.
        let check = self.frame_timeout / 4;
        loop {
            if let Some(since) = self.progress.partial_since()
                && since.elapsed() >= self.frame_timeout
            {
                return Err(RecvError::FrameTimeout);
            }
            let Ok(next) = timeout(check, self.socket.next()).await else {
                continue;
            };
            self.progress.message_complete();
            return match next {
                None => Ok(None),
                Some(Ok(message)) => Ok(Some(message)),
                Some(Err(e)) => Err(RecvError::WebSocket(e.to_string())),
            };
        }
    }

    /// The next binary message as it came, with its wire bytes; `Ok(None)` on close.
    async fn recv_binary(&mut self) -> Result<Option<(Vec<u8>, usize)>, RecvError> {
        loop {
            let Some(message) = self.next_message().await? else {
                return Ok(None);
            };
            match message {
                Message::Binary(bytes) => {
                    if bytes.len() > self.max_frame_bytes {
                        return Err(RecvError::TooLarge {
                            len: bytes.len() as u64,
                            max: self.max_frame_bytes,
                        });
                    }
                    if bytes.is_empty() {
                        return Err(RecvError::EmptyFrame);
                    }
                    // Client frames are masked: 4 mask bytes on top of the header.
                    let wire = bytes.len() + server_frame_header_bytes(bytes.len()) + 4;
                    return Ok(Some((bytes.into(), wire)));
                }
                Message::Text(_) => return Err(RecvError::TextMessage),
                Message::Close(_) => return Ok(None),
                // The WebSocket layer answers pings itself.
                Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => {}
            }
        }
    }
}

impl Transport for WsTransport {
    async fn recv_header(&mut self) -> Result<Option<(Vec<u8>, usize)>, RecvError> {
        self.recv_binary().await
    }

    async fn send_header(&mut self, header: [u8; HEADER_BYTES]) -> Result<usize, SendError> {
        self.send_payload(header.to_vec()).await
    }

    async fn recv(&mut self) -> Result<Option<(ClientMsg, usize)>, RecvError> {
        match self.recv_binary().await? {
            Some((bytes, wire)) => Ok(Some((decode_client(&bytes)?, wire))),
            None => Ok(None),
        }
    }

    async fn send_payload(&mut self, payload: Vec<u8>) -> Result<usize, SendError> {
        let wire = payload.len() + server_frame_header_bytes(payload.len());
        timeout(
            self.write_timeout,
            self.socket.send(Message::Binary(payload.into())),
        )
        .await
        .map_err(|_| SendError::Timeout)?
        .map_err(|e| SendError::WebSocket(e.to_string()))?;
        Ok(wire)
    }

    async fn close(&mut self) {
        let _ = timeout(self.write_timeout, self.socket.close(None)).await;
        // Wait (briefly) for the client's Close so queued client data does not turn the
        // close into a reset that could swallow the last messages sent.
        let _ = timeout(super::tcp::LINGER, async {
            while let Some(Ok(message)) = self.socket.next().await {
                if matches!(message, Message::Close(_)) {
                    break;
                }
            }
        })
        .await;
    }
}
