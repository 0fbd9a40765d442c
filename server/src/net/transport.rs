//! The one seam between the session logic and the wire: a transport yields decoded client
//! messages and sends server messages, whether it is a framed TCP stream or a WebSocket.
//! Errors are classified here so the session can answer each with the right code.

use cas_protocol::msg::{ClientMsg, DecodeError, EncodeError, ServerMsg, encode_server};
use cas_protocol::stream_header::HEADER_BYTES;
use thiserror::Error;

/// Why no message could be read. Each ends the session.
#[derive(Debug, Error)]
pub enum RecvError {
    #[error("frame of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: u64, max: usize },
    #[error("zero-length frame")]
    EmptyFrame,
    #[error("undecodable message: {0}")]
    Malformed(#[from] DecodeError),
    #[error("text WebSocket message; only binary messages carry the protocol")]
    TextMessage,
    #[error("frame left half-sent past the frame timeout")]
    FrameTimeout,
    #[error("connection closed in the middle of a frame")]
    TruncatedFrame,
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("websocket: {0}")]
    WebSocket(String),
}

/// Why a message could not be sent. Each ends the session.
#[derive(Debug, Error)]
pub enum SendError {
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("websocket: {0}")]
    WebSocket(String),
    #[error("peer did not take the message within the write timeout")]
    Timeout,
}

/// A bidirectional message channel to one client.
pub(crate) trait Transport: Send {
    /// The peer's stream header (`cas_protocol::stream_header`), before any message: on TCP
    /// the first [`HEADER_BYTES`] of the stream, on WebSocket the first binary message, as
    /// it came (checking it is the caller's), with its wire bytes; `Ok(None)` if the peer
    /// closed first.
    fn recv_header(
        &mut self,
    ) -> impl Future<Output = Result<Option<(Vec<u8>, usize)>, RecvError>> + Send;

    /// Writes this end's stream header; returns the bytes put on the wire.
    fn send_header(
        &mut self,
        header: [u8; HEADER_BYTES],
    ) -> impl Future<Output = Result<usize, SendError>> + Send;

    /// The next message and the bytes it took on the wire; `Ok(None)` on a clean close.
    /// Must be cancel-safe: the session polls it inside `select!`.
    fn recv(
        &mut self,
    ) -> impl Future<Output = Result<Option<(ClientMsg, usize)>, RecvError>> + Send;

    /// Writes one encoded message; returns the bytes put on the wire (framing included).
    fn send_payload(
        &mut self,
        payload: Vec<u8>,
    ) -> impl Future<Output = Result<usize, SendError>> + Send;

    /// Encodes and writes one message.
    fn send(&mut self, msg: &ServerMsg) -> impl Future<Output = Result<usize, SendError>> + Send {
        let encoded = encode_server(msg);
        async move { self.send_payload(encoded?).await }
    }

    /// Best-effort orderly close.
    fn close(&mut self) -> impl Future<Output = ()> + Send;
}
