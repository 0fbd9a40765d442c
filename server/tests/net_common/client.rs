//! Raw TCP and WebSocket test clients: typed messages for the happy path, raw bytes for
//! fault injection, every wait bounded by [`super::STEP`].

use std::net::SocketAddr;

use cas_protocol::frame;
use cas_protocol::msg::{
    ClientMsg, ErrorCode, ModelInfo, ModelSummary, PROTOCOL_VERSION, ServerMsg, Update,
    decode_server, encode_client,
};
use cas_protocol::stream_header;
use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::timeout;
use tokio_tungstenite::tungstenite::Message;

use super::{CutTracker, MODEL, STEP, TestServer};

/// A test client over either transport; raw access for fault injection.
pub enum Client {
    Tcp { stream: TcpStream, buf: Vec<u8> },
    Ws(Box<tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<TcpStream>>>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Tcp,
    Ws,
}

impl Client {
    pub async fn connect(server: &TestServer, kind: Kind) -> Self {
        match kind {
            Kind::Tcp => Self::tcp(server.tcp).await,
            Kind::Ws => Self::ws(server.http).await,
        }
    }

    /// A TCP client past the stream headers.
    pub async fn tcp(addr: SocketAddr) -> Self {
        let mut client = Self::tcp_raw(addr).await;
        client.exchange_headers(stream_header::header()).await;
        client
    }

    /// A TCP client past the stream headers whose connection comes from `source` (any
    /// 127.x.y.z address is local on Linux): another peer address than the other clients'.
    pub async fn tcp_from(addr: SocketAddr, source: std::net::Ipv4Addr) -> Self {
        let socket = tokio::net::TcpSocket::new_v4().expect("socket");
        socket
            .bind(SocketAddr::from((source, 0)))
            .expect("bind the source address");
        let stream = timeout(STEP, socket.connect(addr))
            .await
            .expect("connect")
            .expect("tcp");
        let mut client = Client::Tcp {
            stream,
            buf: Vec::new(),
        };
        client.exchange_headers(stream_header::header()).await;
        client
    }

    /// A WebSocket client past the stream headers.
    pub async fn ws(addr: SocketAddr) -> Self {
        let mut client = Self::ws_raw(addr).await;
        client.exchange_headers(stream_header::header()).await;
        client
    }

    /// A connected TCP client that has sent nothing yet.
    pub async fn tcp_raw(addr: SocketAddr) -> Self {
        let stream = timeout(STEP, TcpStream::connect(addr))
            .await
            .expect("connect")
            .expect("tcp");
        Client::Tcp {
            stream,
            buf: Vec::new(),
        }
    }

    /// A connected WebSocket client that has sent nothing yet.
    pub async fn ws_raw(addr: SocketAddr) -> Self {
        let url = format!("ws://{addr}/ws");
        let (socket, _) = timeout(STEP, tokio_tungstenite::connect_async(url))
            .await
            .expect("ws connect in time")
            .expect("ws connect");
        Client::Ws(Box::new(socket))
    }

    /// Sends `ours` as the stream header and returns the server's, which must be this
    /// build's.
    pub async fn exchange_headers(&mut self, ours: [u8; stream_header::HEADER_BYTES]) {
        self.send_raw(&ours).await;
        let theirs = self.recv_header().await.expect("server header");
        assert_eq!(theirs, stream_header::header());
    }

    /// The server's stream header; `None` if it closed (or sent a message) instead.
    pub async fn recv_header(&mut self) -> Option<Vec<u8>> {
        timeout(STEP, async {
            match self {
                Client::Tcp { stream, buf } => {
                    while buf.len() < stream_header::HEADER_BYTES {
                        match stream.read_buf(buf).await {
                            Ok(0) | Err(_) => return None,
                            Ok(_) => {}
                        }
                    }
                    Some(buf.drain(..stream_header::HEADER_BYTES).collect())
                }
                Client::Ws(ws) => loop {
                    match ws.next().await {
                        Some(Ok(Message::Binary(bytes))) => return Some(bytes.to_vec()),
                        Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                        Some(Ok(_)) => {}
                    }
                },
            }
        })
        .await
        .expect("server answered in time")
    }

    pub async fn send(&mut self, msg: &ClientMsg) {
        let payload = encode_client(msg).expect("encode");
        match self {
            Client::Tcp { .. } => {
                let mut framed = Vec::new();
                frame::write_frame(&payload, &mut framed).expect("frame");
                self.send_raw(&framed).await;
            }
            Client::Ws(_) => self.send_raw(&payload).await,
        }
    }

    /// Bytes as they are: TCP bytes on the stream, or one binary WebSocket message.
    pub async fn send_raw(&mut self, bytes: &[u8]) {
        let sent = match self {
            Client::Tcp { stream, .. } => stream.write_all(bytes).await.is_ok(),
            Client::Ws(ws) => ws
                .send(Message::Binary(bytes.to_vec().into()))
                .await
                .is_ok(),
        };
        // A server that already closed is fine here; the caller checks what it answered.
        let _ = sent;
    }

    /// The next message; `None` once the server closed (or reset) the connection.
    pub async fn recv(&mut self) -> Option<ServerMsg> {
        timeout(STEP, self.recv_inner())
            .await
            .expect("server answered in time")
    }

    async fn recv_inner(&mut self) -> Option<ServerMsg> {
        match self {
            Client::Tcp { stream, buf } => loop {
                match frame::parse(buf) {
                    Ok((payload, used)) => {
                        let msg = decode_server(payload).expect("server sent a valid message");
                        buf.drain(..used);
                        return Some(msg);
                    }
                    Err(frame::FrameError::Incomplete) => {}
                    Err(e) => panic!("server sent an invalid frame: {e}"),
                }
                match stream.read_buf(buf).await {
                    Ok(0) | Err(_) => return None,
                    Ok(_) => {}
                }
            },
            Client::Ws(ws) => loop {
                match ws.next().await {
                    Some(Ok(Message::Binary(bytes))) => {
                        return Some(decode_server(&bytes).expect("server sent a valid message"));
                    }
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return None,
                    Some(Ok(_)) => {}
                }
            },
        }
    }

    /// Asserts the server closes the connection, skipping anything sent before.
    pub async fn expect_closed(&mut self) {
        while let Some(msg) = self.recv().await {
            assert!(
                matches!(msg, ServerMsg::Error { .. } | ServerMsg::Bye),
                "unexpected {msg:?}"
            );
        }
    }

    pub async fn hello(&mut self) -> Vec<ModelSummary> {
        self.send(&ClientMsg::hello("test")).await;
        match self.recv().await {
            Some(ServerMsg::Welcome {
                version, models, ..
            }) => {
                assert_eq!(version, PROTOCOL_VERSION);
                models
            }
            other => panic!("expected Welcome, got {other:?}"),
        }
    }

    /// Hello + OpenModel; returns the model info and the tracked initial cut.
    pub async fn open(&mut self) -> (ModelInfo, CutTracker) {
        self.hello().await;
        self.send(&ClientMsg::OpenModel { name: MODEL.into() })
            .await;
        let info = match self.recv().await {
            Some(ServerMsg::ModelInfo(info)) => info,
            other => panic!("expected ModelInfo, got {other:?}"),
        };
        let mut tracker = CutTracker::default();
        tracker.apply(&self.expect_update().await);
        (info, tracker)
    }

    pub async fn expect_update(&mut self) -> Update {
        match self.recv().await {
            Some(ServerMsg::Update(update)) => update,
            other => panic!("expected Update, got {other:?}"),
        }
    }

    pub async fn expect_error(&mut self, code: ErrorCode) {
        match self.recv().await {
            Some(ServerMsg::Error { code: got, .. }) => assert_eq!(got, code),
            other => panic!("expected Error {code:?}, got {other:?}"),
        }
    }

    /// Ping/Pong round trip: the session is alive and in sync.
    pub async fn ping(&mut self, nonce: u64) {
        self.send(&ClientMsg::Ping { nonce }).await;
        assert_eq!(self.recv().await, Some(ServerMsg::Pong { nonce }));
    }
}
