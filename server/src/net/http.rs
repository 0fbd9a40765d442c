//! The HTTP listener: `/ws` upgrades to the WebSocket transport, `/healthz` and `/metrics`
//! report on the process, and everything else is the web client's static files (a placeholder
//! page when no directory is given), so one port serves the browser client completely.

use std::net::SocketAddr;
use std::sync::Arc;

use axum::Router;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::{ConnectInfo, State};
use axum::http::header;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tower_http::services::ServeDir;

use super::ServerState;
use super::session;
use super::ws::WsTransport;

#[derive(Clone)]
struct AppState {
    server: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
}

/// Page served at `/` until a web client directory is given with `--static`.
const PLACEHOLDER_INDEX: &str = "<!doctype html>\n<html><head><meta charset=\"utf-8\">\
<title>cas-server</title></head><body>\n<h1>cas-server</h1>\n\
<p>The streaming server is running. No web client directory was given \
(<code>--static DIR</code>); WebSocket clients connect to <code>/ws</code>.</p>\n\
<p><a href=\"/healthz\">/healthz</a> · <a href=\"/metrics\">/metrics</a></p>\n</body></html>\n";

pub(crate) fn router(server: Arc<ServerState>, shutdown: watch::Receiver<bool>) -> Router {
    let static_dir = server.static_dir.clone();
    let router = Router::new()
        .route("/ws", get(upgrade))
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics));
    let router = match static_dir {
        Some(dir) => router.fallback_service(ServeDir::new(dir)),
        None => router.route("/", get(|| async { Html(PLACEHOLDER_INDEX) })),
    };
    router.with_state(AppState { server, shutdown })
}

/// Serves HTTP until `shutdown` flips; upgraded WebSockets watch it themselves.
pub(crate) async fn serve(
    listener: TcpListener,
    server: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
) {
    let mut stop = shutdown.clone();
    let app = router(server, shutdown).into_make_service_with_connect_info::<SocketAddr>();
    let served = axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            super::stopped(&mut stop).await;
        })
        .await;
    if let Err(e) = served {
        tracing::error!("http listener failed: {e}");
    }
    tracing::debug!("http listener stopped");
}

async fn upgrade(
    ws: WebSocketUpgrade,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    State(app): State<AppState>,
) -> Response {
    let max = app.server.limits.max_frame_bytes;
    ws.max_message_size(max)
        .max_frame_size(max)
        .on_upgrade(move |socket| async move {
            let transport = WsTransport::new(socket, &app.server.limits);
            session::serve_connection(transport, app.server, app.shutdown, peer, "ws").await;
        })
}

async fn healthz(State(app): State<AppState>) -> impl IntoResponse {
    let models = app.server.models().count();
    let sessions = app.server.metrics.sessions();
    (
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        format!("ok\nmodels {models}\nsessions {sessions}\n"),
    )
}

async fn metrics(State(app): State<AppState>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        app.server.metrics.render(),
    )
}
