//! Native client transport (TCP and WebSocket) to the streaming server, used by the headless
//! probe, the desktop app and tests. Both speak the same payloads (`cas_protocol::msg`): TCP with
//! the u32 length prefix of `cas_protocol::frame`, WebSocket one binary message per payload.
//! Each connection opens with the stream headers (`cas_protocol::stream_header`), so a server
//! of another version is named before any message is decoded. Every byte read from or
//! written to the socket is counted, framing and handshake included,
//! so bandwidth figures are what the link really carried. On wasm32, `web.rs` (the page's
//! WebSocket) is compiled as this module instead (see the crate root).

mod counting;
mod endpoint;
pub mod tls;

#[cfg(test)]
mod tests;

/// A blocking fake server's half of the stream headers (the viewer's tests): reads and checks
/// the client's header and answers with this build's.
#[cfg(test)]
pub(crate) fn fake_server_headers(stream: &mut std::net::TcpStream) {
    use std::io::{Read, Write};
    let mut header = [0u8; HEADER_BYTES];
    stream.read_exact(&mut header).expect("client header");
    assert_eq!(stream_header::check(&header), Ok(PROTOCOL_VERSION));
    stream
        .write_all(&stream_header::header())
        .expect("server header");
}

use std::sync::Arc;

use cas_protocol::frame::{self, FrameError};
use cas_protocol::msg::{
    ClientMsg, DecodeError, EncodeError, PROTOCOL_VERSION, ServerMsg, decode_server, encode_client,
};
use cas_protocol::stream_header::{self, HEADER_BYTES, HeaderError};
use futures_util::{SinkExt, StreamExt};
use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;

pub use counting::ByteCounters;
pub use endpoint::{Endpoint, TransportKind};
pub use tls::{TlsConnectError, Trust, TrustError, set_trust};

use counting::CountingStream;
use tls::Socket;

/// Why a connection failed or a message could not be exchanged.
#[derive(Debug, Error)]
pub enum ConnError {
    #[error(
        "bad server address {0:?}: expected tcp://HOST:PORT, HOST:PORT, ws://HOST:PORT/PATH, or tls:// or wss:// for the same in TLS"
    )]
    BadUrl(String),
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("websocket: {0}")]
    WebSocket(String),
    #[error("server sent an invalid frame: {0}")]
    Frame(FrameError),
    #[error("server sent an undecodable message: {0}")]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error("server sent a text WebSocket message")]
    TextMessage,
    #[error("connection closed by the server")]
    Closed,
    #[error("server's stream header: {0}")]
    Header(#[from] HeaderError),
    #[error(transparent)]
    Tls(#[from] TlsConnectError),
    #[error(
        "the server closed before sending its stream header (a server older than protocol \
         version {PROTOCOL_VERSION}, a TLS port reached without tls:// or wss://, or not a \
         streaming server)"
    )]
    NoHeader,
}

impl From<tokio_tungstenite::tungstenite::Error> for ConnError {
    fn from(e: tokio_tungstenite::tungstenite::Error) -> Self {
        use tokio_tungstenite::tungstenite::Error as E;
        match e {
            E::ConnectionClosed | E::AlreadyClosed => ConnError::Closed,
            E::Io(io) => ConnError::Io(io),
            other => ConnError::WebSocket(other.to_string()),
        }
    }
}

enum Inner {
    Tcp { stream: Socket, buf: Vec<u8> },
    Ws(Box<WebSocketStream<Socket>>),
}

/// One connection to a server.
pub struct Connection {
    inner: Inner,
    endpoint: Endpoint,
    counters: Arc<ByteCounters>,
}

impl std::fmt::Debug for Connection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Connection")
            .field("endpoint", &self.endpoint)
            .field("bytes_in", &self.bytes_in())
            .field("bytes_out", &self.bytes_out())
            .finish()
    }
}

impl Connection {
    /// Connects to `tcp://HOST:PORT` (or `HOST:PORT`) or `ws://HOST:PORT/PATH`, or to
    /// `tls://` and `wss://` (verified as [`set_trust`] said).
    pub async fn connect(url: &str) -> Result<Self, ConnError> {
        Self::connect_endpoint(Endpoint::parse(url)?, Arc::default()).await
    }

    /// Connects to a parsed endpoint, counting into `counters`: a caller that hands the
    /// connection to another thread (the viewer's link) can read them from the start.
    pub async fn connect_endpoint(
        endpoint: Endpoint,
        counters: Arc<ByteCounters>,
    ) -> Result<Self, ConnError> {
        let tcp = TcpStream::connect(endpoint.authority()).await?;
        // Updates are latency-bound and written whole; do not let Nagle hold small Views.
        tcp.set_nodelay(true)?;
        let counted = CountingStream::new(tcp, Arc::clone(&counters));
        let stream = match endpoint.tls {
            true => Socket::tls(counted, endpoint.host()).await?,
            false => Socket::Plain(counted),
        };
        let inner = match endpoint.kind {
            TransportKind::Tcp => Inner::Tcp {
                stream,
                buf: Vec::new(),
            },
            TransportKind::WebSocket => {
                let config = WebSocketConfig::default()
                    .max_message_size(Some(frame::MAX_FRAME_BYTES))
                    .max_frame_size(Some(frame::MAX_FRAME_BYTES));
                let (ws, _response) = tokio_tungstenite::client_async_with_config(
                    endpoint.url.as_str(),
                    stream,
                    Some(config),
                )
                .await?;
                Inner::Ws(Box::new(ws))
            }
        };
        let mut connection = Self {
            inner,
            endpoint,
            counters,
        };
        connection.exchange_headers().await?;
        Ok(connection)
    }

    /// Sends this build's stream header and checks the server's, before any message.
    async fn exchange_headers(&mut self) -> Result<(), ConnError> {
        let ours = stream_header::header();
        let theirs = match &mut self.inner {
            Inner::Tcp { stream, buf } => {
                stream.write_all(&ours).await?;
                while buf.len() < HEADER_BYTES {
                    buf.reserve(1024);
                    if stream.read_buf(buf).await? == 0 {
                        return Err(ConnError::NoHeader);
                    }
                }
                // A message right behind the header stays buffered for `recv`.
                buf.drain(..HEADER_BYTES).collect::<Vec<u8>>()
            }
            Inner::Ws(ws) => {
                ws.send(Message::Binary(ours.to_vec().into())).await?;
                loop {
                    match ws.next().await {
                        None => return Err(ConnError::NoHeader),
                        Some(message) => match message.map_err(ConnError::from) {
                            Ok(Message::Binary(bytes)) => break bytes.to_vec(),
                            Ok(Message::Text(_)) => return Err(ConnError::TextMessage),
                            Ok(Message::Close(_)) | Err(ConnError::Closed) => {
                                return Err(ConnError::NoHeader);
                            }
                            Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_)) => {}
                            Err(e) => return Err(e),
                        },
                    }
                }
            }
        };
        stream_header::check(&theirs)?;
        Ok(())
    }

    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// Bytes received on the socket so far (payloads, framing, handshake).
    pub fn bytes_in(&self) -> u64 {
        self.counters.bytes_in()
    }

    /// Bytes sent on the socket so far (payloads, framing, handshake).
    pub fn bytes_out(&self) -> u64 {
        self.counters.bytes_out()
    }

    /// Shared counters, readable while the connection is borrowed elsewhere.
    pub fn counters(&self) -> Arc<ByteCounters> {
        Arc::clone(&self.counters)
    }

    pub async fn send(&mut self, msg: &ClientMsg) -> Result<(), ConnError> {
        let payload = encode_client(msg)?;
        match &mut self.inner {
            Inner::Tcp { stream, .. } => {
                let mut framed = Vec::with_capacity(frame::PREFIX_BYTES + payload.len());
                frame::write_frame(&payload, &mut framed).map_err(ConnError::Frame)?;
                stream.write_all(&framed).await?;
            }
            Inner::Ws(ws) => ws.send(Message::Binary(payload.into())).await?,
        }
        Ok(())
    }

    /// The next server message; `ConnError::Closed` once the server has closed.
    /// Cancel-safe: partial TCP frames stay buffered in `self`.
    pub async fn recv(&mut self) -> Result<ServerMsg, ConnError> {
        match &mut self.inner {
            Inner::Tcp { stream, buf } => loop {
                match frame::parse(buf) {
                    Ok((payload, used)) => {
                        let msg = decode_server(payload);
                        buf.drain(..used);
                        return Ok(msg?);
                    }
                    Err(FrameError::Incomplete) => {}
                    Err(e) => return Err(ConnError::Frame(e)),
                }
                buf.reserve(16 * 1024);
                if stream.read_buf(buf).await? == 0 {
                    return Err(ConnError::Closed);
                }
            },
            Inner::Ws(ws) => loop {
                match ws.next().await {
                    None => return Err(ConnError::Closed),
                    Some(message) => match message? {
                        Message::Binary(bytes) => return Ok(decode_server(&bytes)?),
                        Message::Text(_) => return Err(ConnError::TextMessage),
                        Message::Close(_) => return Err(ConnError::Closed),
                        Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => {}
                    },
                }
            },
        }
    }

    /// Orderly close (best effort): Bye is the caller's to send; this ends the transport.
    pub async fn close(&mut self) {
        match &mut self.inner {
            Inner::Tcp { stream, .. } => {
                let _ = stream.shutdown().await;
            }
            Inner::Ws(ws) => {
                // The inherent close (Close frame + flush); named explicitly because `SinkExt::close`
                // shadows it only when futures' `alloc` feature is on in the build.
                let _ = WebSocketStream::close(ws, None).await;
            }
        }
    }
}
