//! The client transport against minimal in-test servers on loopback: message round trips on
//! both transports, exact byte counts on TCP, reassembly of split frames, and typed errors for
//! bad frames and closes.

use cas_protocol::frame;
use cas_protocol::msg::{ClientMsg, ServerMsg, decode_client, encode_server};
use futures_util::{SinkExt, StreamExt};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio_tungstenite::tungstenite::Message;

use super::*;

fn framed(msg: &ServerMsg) -> Vec<u8> {
    let mut out = Vec::new();
    frame::write_frame(&encode_server(msg).expect("encode"), &mut out).expect("frame");
    out
}

/// The fake server's half of the stream headers: checks the client's, answers with `reply`.
async fn tcp_headers(socket: &mut tokio::net::TcpStream, reply: [u8; HEADER_BYTES]) {
    let mut header = [0u8; HEADER_BYTES];
    socket.read_exact(&mut header).await.expect("header");
    assert_eq!(header, stream_header::header());
    socket.write_all(&reply).await.expect("write header");
}

fn welcome() -> ServerMsg {
    ServerMsg::Welcome {
        version: 1,
        server_name: "fake".into(),
        models: Vec::new(),
        packed_updates: true,
    }
}

#[test]
fn endpoints_parse() {
    let tcp = Endpoint::parse("tcp://127.0.0.1:7878").expect("tcp");
    assert_eq!(
        (tcp.kind, tcp.authority()),
        (TransportKind::Tcp, "127.0.0.1:7878")
    );
    let ws = Endpoint::parse("ws://localhost:8080/ws").expect("ws");
    assert_eq!(
        (ws.kind, ws.authority()),
        (TransportKind::WebSocket, "localhost:8080")
    );
    let bare = Endpoint::parse("localhost:7878").expect("bare");
    assert_eq!(
        (bare.kind, bare.authority()),
        (TransportKind::Tcp, "localhost:7878")
    );
    assert_eq!(
        Endpoint::parse("ws://[::1]:80").expect("v6").url,
        "ws://[::1]:80/"
    );
    assert!(!tcp.tls && !ws.tls && !bare.tls);
    let tls = Endpoint::parse("tls://example.org:7443").expect("tls");
    assert_eq!(
        (tls.kind, tls.tls, tls.host()),
        (TransportKind::Tcp, true, "example.org")
    );
    let wss = Endpoint::parse("wss://[::1]:8443/ws").expect("wss");
    assert_eq!(
        (wss.kind, wss.tls, wss.host(), wss.authority()),
        (TransportKind::WebSocket, true, "::1", "[::1]:8443")
    );
    for bad in [
        "",
        "http://x:1",
        "tcp://x",
        "tcp://:80",
        "tcp://x:99999",
        "tcp://x:1/path",
        "tls://x:1/path",
        "https://x:1/ws",
        "localhost",
        "x:1/ws",
    ] {
        assert!(
            matches!(Endpoint::parse(bad), Err(ConnError::BadUrl(_))),
            "{bad}"
        );
    }
}

#[tokio::test]
async fn tcp_round_trip_counts_every_byte_and_reassembles_split_frames() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let reply = [framed(&welcome()), framed(&ServerMsg::Pong { nonce: 9 })].concat();
    let reply_len = reply.len();
    let server = tokio::spawn(async move {
        let (mut socket, _) = listener.accept().await.expect("accept");
        tcp_headers(&mut socket, stream_header::header()).await;
        let mut prefix = [0u8; 4];
        socket.read_exact(&mut prefix).await.expect("prefix");
        let mut payload = vec![0u8; u32::from_le_bytes(prefix) as usize];
        socket.read_exact(&mut payload).await.expect("payload");
        let hello = decode_client(&payload).expect("hello");
        // Split inside the first frame's prefix and inside the second frame.
        for part in [
            &reply[..2],
            &reply[2..reply.len() - 3],
            &reply[reply.len() - 3..],
        ] {
            socket.write_all(part).await.expect("write");
            socket.flush().await.expect("flush");
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        (hello, 4 + payload.len())
    });
    let mut conn = Connection::connect(&format!("tcp://{addr}"))
        .await
        .expect("connect");
    let hello = ClientMsg::hello("t");
    conn.send(&hello).await.expect("send");
    assert_eq!(conn.recv().await.expect("welcome"), welcome());
    assert_eq!(
        conn.recv().await.expect("pong"),
        ServerMsg::Pong { nonce: 9 }
    );
    let (got, hello_wire) = server.await.expect("server");
    assert_eq!(got, hello);
    assert_eq!(conn.bytes_out(), (HEADER_BYTES + hello_wire) as u64);
    assert_eq!(conn.bytes_in(), (HEADER_BYTES + reply_len) as u64);
    assert!(matches!(conn.recv().await, Err(ConnError::Closed)));
}

#[tokio::test]
async fn tcp_oversize_prefix_from_the_server_is_a_frame_error() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let (mut socket, _) = listener.accept().await.expect("accept");
        tcp_headers(&mut socket, stream_header::header()).await;
        socket
            .write_all(&u32::MAX.to_le_bytes())
            .await
            .expect("write");
        socket
    });
    let mut conn = Connection::connect(&format!("tcp://{addr}"))
        .await
        .expect("connect");
    assert!(matches!(
        conn.recv().await,
        Err(ConnError::Frame(frame::FrameError::Invalid(_)))
    ));
    drop(server.await);
}

#[tokio::test]
async fn websocket_round_trip_counts_handshake_and_framing() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let (socket, _) = listener.accept().await.expect("accept");
        let mut ws = tokio_tungstenite::accept_async(socket)
            .await
            .expect("handshake");
        let Some(Ok(Message::Binary(header))) = ws.next().await else {
            panic!("no header")
        };
        assert_eq!(&header[..], &stream_header::header()[..]);
        ws.send(Message::Binary(stream_header::header().to_vec().into()))
            .await
            .expect("send header");
        let Some(Ok(Message::Binary(bytes))) = ws.next().await else {
            panic!("no message")
        };
        let hello = decode_client(&bytes).expect("hello");
        let reply = encode_server(&welcome()).expect("encode");
        let reply_len = reply.len();
        ws.send(Message::Binary(reply.into())).await.expect("send");
        ws.send(Message::Text("not protocol".into()))
            .await
            .expect("send");
        (hello, reply_len)
    });
    let mut conn = Connection::connect(&format!("ws://{addr}/ws"))
        .await
        .expect("connect");
    let after_handshake = conn.bytes_in();
    assert!(
        after_handshake > 100,
        "handshake response not counted: {after_handshake}"
    );
    conn.send(&ClientMsg::Ping { nonce: 1 })
        .await
        .expect("send");
    assert_eq!(conn.recv().await.expect("welcome"), welcome());
    let (hello, reply_len) = server.await.expect("server");
    assert_eq!(hello, ClientMsg::Ping { nonce: 1 });
    // At least the payload plus a 2-byte frame header arrived after the handshake.
    assert!(conn.bytes_in() >= after_handshake + reply_len as u64 + 2);
    assert!(matches!(conn.recv().await, Err(ConnError::TextMessage)));
}

#[tokio::test]
async fn a_server_of_another_version_is_named_before_any_message() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let (mut socket, _) = listener.accept().await.expect("accept");
        let newer = stream_header::header_for(PROTOCOL_VERSION + 1);
        tcp_headers(&mut socket, newer).await;
        socket
    });
    let err = Connection::connect(&format!("tcp://{addr}"))
        .await
        .expect_err("another version");
    assert!(
        matches!(
            err,
            ConnError::Header(HeaderError::VersionMismatch { ours, theirs })
                if ours == PROTOCOL_VERSION && theirs == PROTOCOL_VERSION + 1
        ),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains(&format!("version {}", PROTOCOL_VERSION + 1)),
        "{text}"
    );
    drop(server.await);
}

#[tokio::test]
async fn a_server_without_the_header_is_refused_clearly() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    // A server from before the header answers the client's header with a framed message.
    let server = tokio::spawn(async move {
        let (mut socket, _) = listener.accept().await.expect("accept");
        let mut header = [0u8; HEADER_BYTES];
        socket.read_exact(&mut header).await.expect("header");
        socket.write_all(&framed(&welcome())).await.expect("write");
        socket
    });
    let err = Connection::connect(&format!("tcp://{addr}"))
        .await
        .expect_err("no header");
    assert!(
        matches!(err, ConnError::Header(HeaderError::NotThisProtocol { .. })),
        "{err}"
    );
    drop(server.await);
    // One that closes at once.
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let (socket, _) = listener.accept().await.expect("accept");
        drop(socket);
    });
    let err = Connection::connect(&format!("tcp://{addr}"))
        .await
        .expect_err("closed");
    assert!(
        matches!(err, ConnError::NoHeader | ConnError::Io(_)),
        "{err}"
    );
    drop(server.await);
}
