//! Access tokens end to end: a server with a token key serving two models, and clients that
//! present no token, a forged one, an expired one, or one granting one model. Nothing of a
//! model leaves before its token is checked: refused Hellos get one Unauthorized Error and
//! the close; a granted client sees only its model in Welcome and is refused the other on
//! OpenModel and on Resume.

// Test helpers outside #[test] functions fail loudly too.
#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, SystemTime};

use cas_client::connection::{ConnError, Connection};
use cas_protocol::NodeId;
use cas_protocol::msg::{ClientMsg, ErrorCode, ServerMsg};
use cas_server::archive::Archive;
use cas_server::cut::ServedModel;
use cas_server::net::token::TokenKey;
use cas_server::net::{Limits, ModelEntry, ServerState};
use common::{BUNNY, archive_path};
use tokio::sync::oneshot;
use tokio::time::timeout;

const STEP: Duration = Duration::from_secs(20);
const SECRET: [u8; 32] = [42; 32];

struct Server {
    tcp: SocketAddr,
    http: SocketAddr,
    _stop: oneshot::Sender<()>,
}

/// The bunny twice, as `bunny` and `bunny-private`, behind tokens signed with [`SECRET`].
async fn start() -> Option<Server> {
    let path = archive_path(&BUNNY)?;
    let archive = Archive::open(&path).unwrap();
    let entries = ["bunny", "bunny-private"]
        .map(|name| ModelEntry::new(ServedModel::from_archive(name, &archive).unwrap()))
        .into();
    let mut state = ServerState::new("tokens", entries, Limits::default(), None).unwrap();
    state.tokens = TokenKey::from_bytes(&SECRET);
    let (tcp, http, stop) = common::spawn_server(Arc::new(state)).await;
    Some(Server {
        tcp,
        http,
        _stop: stop,
    })
}

fn token(model: &str, valid_for_s: i64) -> String {
    let now = SystemTime::now();
    let expires = match valid_for_s >= 0 {
        true => now + Duration::from_secs(valid_for_s as u64),
        false => now - Duration::from_secs(valid_for_s.unsigned_abs()),
    };
    TokenKey::from_bytes(&SECRET).unwrap().mint(model, expires)
}

async fn recv(conn: &mut Connection) -> Result<ServerMsg, ConnError> {
    timeout(STEP, conn.recv()).await.unwrap()
}

async fn hello(url: &str, token: Option<String>) -> (Connection, ServerMsg) {
    let mut conn = timeout(STEP, Connection::connect(url))
        .await
        .unwrap()
        .unwrap();
    conn.send(&ClientMsg::hello_with_token("tokens", token))
        .await
        .unwrap();
    let answer = recv(&mut conn).await.unwrap();
    (conn, answer)
}

/// Hello with `token` is answered by one Unauthorized Error whose text has `needle`, and
/// then the connection closes.
async fn refused(url: &str, token: Option<String>, needle: &str) {
    let (mut conn, answer) = hello(url, token).await;
    match answer {
        ServerMsg::Error {
            code: ErrorCode::Unauthorized,
            message,
        } => assert!(message.contains(needle), "{url}: {message}"),
        other => panic!("{url}: expected Unauthorized, got {other:?}"),
    }
    assert!(matches!(recv(&mut conn).await, Err(ConnError::Closed)));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hellos_without_a_valid_token_get_nothing_but_the_error() {
    let Some(server) = start().await else { return };
    let other_key = TokenKey::from_bytes(&[7; 32]).unwrap();
    let forged = other_key.mint("*", SystemTime::now() + Duration::from_secs(60));
    for url in [
        format!("tcp://{}", server.tcp),
        format!("ws://{}/ws", server.http),
    ] {
        refused(&url, None, "needs an access token").await;
        refused(&url, Some(forged.clone()), "not one this server issued").await;
        refused(&url, Some(token("bunny", -5)), "expired").await;
        refused(&url, Some("garbage".into()), "not one this server issued").await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_opens_its_model_and_no_other() {
    let Some(server) = start().await else { return };
    let url = format!("tcp://{}", server.tcp);
    let (mut conn, welcome) = hello(&url, Some(token("bunny", 600))).await;
    let ServerMsg::Welcome { models, .. } = welcome else {
        panic!("no Welcome: {welcome:?}")
    };
    let names: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["bunny"]);

    for msg in [
        ClientMsg::OpenModel {
            name: "bunny-private".into(),
        },
        ClientMsg::Resume {
            model: "bunny-private".into(),
            cut: vec![NodeId(2), NodeId(3)],
            hollow: Vec::new(),
        },
        // A name that does not exist is refused the same way: names cannot be probed.
        ClientMsg::OpenModel {
            name: "no-such-model".into(),
        },
    ] {
        conn.send(&msg).await.unwrap();
        match recv(&mut conn).await.unwrap() {
            ServerMsg::Error {
                code: ErrorCode::Unauthorized,
                message,
            } => assert!(message.contains("grants \"bunny\""), "{message}"),
            other => panic!("{msg:?}: expected Unauthorized, got {other:?}"),
        }
    }
    conn.send(&ClientMsg::OpenModel {
        name: "bunny".into(),
    })
    .await
    .unwrap();
    assert!(matches!(
        recv(&mut conn).await.unwrap(),
        ServerMsg::ModelInfo(_)
    ));
    assert!(matches!(
        recv(&mut conn).await.unwrap(),
        ServerMsg::Update(_)
    ));

    // A token for every model lists both.
    let (_conn, welcome) = hello(&format!("ws://{}/ws", server.http), Some(token("*", 60))).await;
    let ServerMsg::Welcome { models, .. } = welcome else {
        panic!("no Welcome: {welcome:?}")
    };
    assert_eq!(models.len(), 2);
}
