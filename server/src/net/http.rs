//! The HTTP listener: `/ws` upgrades to the WebSocket transport, `/healthz` and `/metrics`
//! report on the process, and everything else is the web client's static files (a placeholder
//! page when no directory is given), so one port serves the browser client completely.

use std::net::SocketAddr;
use std::pin::pin;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Extension, Router};
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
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

/// The main HTTP port: `/ws`, `/healthz`, `/metrics` unless it has its own listener, and the
/// static files, every response with the headers of [`security_headers`].
pub(crate) fn router(
    server: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
    with_metrics: bool,
) -> Router {
    let static_dir = server.static_dir.clone();
    let router = Router::new()
        .route("/ws", get(upgrade))
        .route("/healthz", get(healthz));
    let router = match with_metrics {
        true => router.route("/metrics", get(metrics)),
        false => router,
    };
    let router = match static_dir {
        Some(dir) => {
            let root = Arc::new(std::fs::canonicalize(&dir).unwrap_or(dir));
            let files = Router::new()
                .fallback_service(ServeDir::new(root.as_path()))
                .layer(axum::middleware::from_fn_with_state(root, inside_root));
            router.fallback_service(files)
        }
        None => router.route("/", get(|| async { Html(PLACEHOLDER_INDEX) })),
    };
    let hsts = server.tls.is_some();
    router
        .layer(axum::middleware::from_fn_with_state(hsts, security_headers))
        .with_state(AppState { server, shutdown })
}

/// The scraper's listener (`serve --metrics-http`): `/metrics` and `/healthz` only.
pub(crate) fn metrics_router(server: Arc<ServerState>, shutdown: watch::Receiver<bool>) -> Router {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .with_state(AppState { server, shutdown })
}

/// What the page may load and do: its own scripts and wasm (`'wasm-unsafe-eval'` compiles the
/// module; no `eval`), its own styles plus inline ones (egui's canvas and the page's small
/// `<style>`), WebSockets to any server (`?server=` may name another), no frames, no forms.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self' \
'wasm-unsafe-eval'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; \
connect-src 'self' ws: wss:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'; \
object-src 'none'";

/// Strict headers on every HTTP response: the CSP above, no MIME sniffing, no referrer, no
/// framing, and over TLS a year of HSTS.
async fn security_headers(State(hsts): State<bool>, request: Request, next: Next) -> Response {
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    let set = [
        (header::CONTENT_SECURITY_POLICY, CONTENT_SECURITY_POLICY),
        (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
        (header::REFERRER_POLICY, "no-referrer"),
        (header::X_FRAME_OPTIONS, "DENY"),
    ];
    for (name, value) in set {
        headers.insert(name, header::HeaderValue::from_static(value));
    }
    if hsts {
        headers.insert(
            header::STRICT_TRANSPORT_SECURITY,
            header::HeaderValue::from_static("max-age=31536000"),
        );
    }
    response
}

/// Refuses (404) a static path that resolves outside the `--static` root through a symlink.
/// `ServeDir` already refuses `..` and absolute components; symlinks it follows.
async fn inside_root(
    State(root): State<Arc<std::path::PathBuf>>,
    request: Request,
    next: Next,
) -> Response {
    let decoded = percent_encoding::percent_decode_str(request.uri().path()).decode_utf8();
    if let Ok(path) = decoded {
        let candidate = root.join(path.trim_start_matches('/'));
        // A directory is served as its index.html.
        let index = candidate.join("index.html");
        for p in [&candidate, &index] {
            if let Ok(real) = tokio::fs::canonicalize(p).await
                && !real.starts_with(root.as_path())
            {
                tracing::warn!(path = %path, "static path leaves the root through a link");
                return StatusCode::NOT_FOUND.into_response();
            }
        }
    }
    next.run(request).await
}

/// Serves HTTP/1.1 until `shutdown` flips; upgraded WebSockets watch it themselves. Each
/// connection gets `Limits::frame_timeout` to send its request headers, so a half-sent request
/// (slowloris on the HTTP port) is dropped like a half-sent TCP frame.
/// `tls_if_configured`: the main port speaks TLS when the server has a certificate; the
/// scraper's port is always plain.
pub(crate) async fn serve(
    listener: TcpListener,
    app: Router,
    server: Arc<ServerState>,
    shutdown: watch::Receiver<bool>,
    tls_if_configured: bool,
) {
    let header_timeout = server.limits.frame_timeout;
    let grace = server.limits.shutdown_grace;
    let mut stop = shutdown.clone();
    loop {
        let accepted = tokio::select! {
            () = super::stopped(&mut stop) => break,
            accepted = listener.accept() => accepted,
        };
        let (stream, peer) = match accepted {
            Ok(pair) => pair,
            Err(e) => {
                tracing::warn!("http accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let service = TowerToHyperService::new(app.clone().layer(Extension(ConnectInfo(peer))));
        let stop = shutdown.clone();
        let server = Arc::clone(&server);
        tokio::spawn(async move {
            let tls = server.tls.as_ref().filter(|_| tls_if_configured);
            let finished = match tls {
                None => serve_one(TokioIo::new(stream), service, stop, header_timeout, grace).await,
                Some(tls) => {
                    // The handshake holds a place among the address's handshakes, as a
                    // WebSocket's stream header does.
                    let Some(slot) = super::session::handshake_slot(&server, peer) else {
                        return;
                    };
                    let Some(stream) = super::tls::accept(tls.http(), stream, &server, peer).await
                    else {
                        return;
                    };
                    drop(slot);
                    serve_one(TokioIo::new(stream), service, stop, header_timeout, grace).await
                }
            };
            if let Err(e) = finished {
                tracing::debug!(%peer, "http connection ended: {e}");
            }
        });
    }
    tracing::debug!("http listener stopped");
}

/// One HTTP/1.1 connection (plain or TLS) until it ends or shutdown flips, then the request
/// in flight is finished within the grace period.
async fn serve_one<I, S>(
    io: I,
    service: S,
    mut stop: watch::Receiver<bool>,
    header_timeout: Duration,
    grace: Duration,
) -> Result<(), hyper::Error>
where
    I: hyper::rt::Read + hyper::rt::Write + Unpin + Send + 'static,
    S: hyper::service::HttpService<hyper::body::Incoming> + Send,
    S::Future: Send + 'static,
    S::ResBody: Send + 'static,
    <S::ResBody as hyper::body::Body>::Data: Send,
    <S::ResBody as hyper::body::Body>::Error: Into<Box<dyn std::error::Error + Send + Sync>>,
{
    let connection = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(header_timeout)
        .serve_connection(io, service)
        .with_upgrades();
    let mut connection = pin!(connection);
    tokio::select! {
        finished = connection.as_mut() => finished,
        () = super::stopped(&mut stop) => {
            connection.as_mut().graceful_shutdown();
            tokio::time::timeout(grace, connection).await.unwrap_or(Ok(()))
        }
    }
}

async fn upgrade(
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    State(app): State<AppState>,
    mut request: Request,
) -> Response {
    let headers = request.headers();
    if let Some(origin) = headers.get(header::ORIGIN)
        && !origin_allowed(&app.server.allowed_origins, origin.to_str().unwrap_or(""))
    {
        tracing::info!(%peer, origin = ?origin, "refused: WebSocket from an origin not allowed");
        return (
            StatusCode::FORBIDDEN,
            "this page's origin may not open the viewer's WebSocket (serve --allow-origin)\n",
        )
            .into_response();
    }
    let key = match super::ws::upgrade_key(headers) {
        Ok(key) => key,
        Err(refusal) => return refusal,
    };
    let Some(on_upgrade) = request
        .extensions_mut()
        .remove::<hyper::upgrade::OnUpgrade>()
    else {
        // A connection hyper cannot hand over (not HTTP/1.1 with upgrades on).
        return (
            StatusCode::BAD_REQUEST,
            "this connection cannot be upgraded\n",
        )
            .into_response();
    };
    tokio::spawn(async move {
        match on_upgrade.await {
            Ok(upgraded) => {
                let transport = WsTransport::new(upgraded, &app.server.limits).await;
                session::serve_connection(transport, app.server, app.shutdown, peer, "ws").await;
            }
            Err(e) => tracing::debug!(%peer, "WebSocket upgrade failed: {e}"),
        }
    });
    super::ws::switching_protocols(&key)
}

/// Whether a page of `origin` may open the WebSocket: any when the list is empty, else an
/// exact match (scheme, host and port; ASCII case and a trailing `/` ignored).
pub(crate) fn origin_allowed(allowed: &[String], origin: &str) -> bool {
    let norm = |o: &str| o.trim().trim_end_matches('/').to_ascii_lowercase();
    allowed.is_empty() || allowed.iter().any(|a| norm(a) == norm(origin))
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
