//! WebSocket transport: one binary message per protocol payload (the stream header first), no
//! length prefix. The
//! message size limit is enforced by the WebSocket layer (configured at upgrade) and again here.

use std::time::Duration;

use axum::extract::ws::{Message, WebSocket};
use cas_protocol::msg::{ClientMsg, decode_client};
use cas_protocol::stream_header::HEADER_BYTES;
use tokio::time::timeout;

use super::transport::{RecvError, SendError, Transport};

pub(crate) struct WsTransport {
    socket: WebSocket,
    max_frame_bytes: usize,
    write_timeout: Duration,
}

impl WsTransport {
    pub(crate) fn new(socket: WebSocket, limits: &super::Limits) -> Self {
        Self {
            socket,
            max_frame_bytes: limits.max_frame_bytes,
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
    /// The next binary message as it came, with its wire bytes; `Ok(None)` on close.
    async fn recv_binary(&mut self) -> Result<Option<(Vec<u8>, usize)>, RecvError> {
        loop {
            let Some(message) = self.socket.recv().await else {
                return Ok(None);
            };
            match message.map_err(|e| RecvError::WebSocket(e.to_string()))? {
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
                Message::Ping(_) | Message::Pong(_) => {}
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
        let _ = timeout(self.write_timeout, self.socket.send(Message::Close(None))).await;
        // Wait (briefly) for the client's Close so queued client data does not turn the
        // close into a reset that could swallow the last messages sent.
        let _ = timeout(super::tcp::LINGER, async {
            while let Some(Ok(message)) = self.socket.recv().await {
                if matches!(message, Message::Close(_)) {
                    break;
                }
            }
        })
        .await;
    }
}
