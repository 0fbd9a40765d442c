//! The `serve` subcommand: load every archive once, bind the TCP and HTTP listeners and stream
//! until SIGINT/SIGTERM. Model names are the archives' file stems.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use tokio::net::TcpListener;

use crate::net::{self, Limits, Listeners, ModelEntry, ServerState};

/// Stream archives to TCP and WebSocket clients; serve the web client over HTTP.
#[derive(Args, Debug, Clone)]
pub struct ServeArgs {
    /// Archives to serve (`.cas`); each is named after its file stem.
    #[arg(required = true, value_name = "MODEL.cas")]
    pub models: Vec<PathBuf>,
    /// Raw TCP listener (length-prefixed frames).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:7878")]
    pub tcp: SocketAddr,
    /// Do not open the TCP listener.
    #[arg(long)]
    pub no_tcp: bool,
    /// HTTP listener: web client, `/ws`, `/healthz`, `/metrics`.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
    /// Do not open the HTTP listener.
    #[arg(long)]
    pub no_http: bool,
    /// Serve `/metrics` (and `/healthz`) on this address only, plain HTTP, for the scraper;
    /// the main HTTP port then answers `/metrics` with 404.
    #[arg(long, value_name = "ADDR")]
    pub metrics_http: Option<SocketAddr>,
    /// Origins whose pages may open the WebSocket, e.g. https://viewer.example.org
    /// (repeatable; default: any). Clients that send no Origin (non-browser) are not affected.
    #[arg(long = "allow-origin", value_name = "ORIGIN")]
    pub allow_origins: Vec<String>,
    /// Directory with the web client's files (placeholder page when absent).
    #[arg(long = "static", value_name = "DIR")]
    pub static_dir: Option<PathBuf>,
    /// Concurrent clients; one more is refused with TooManyClients.
    #[arg(long, default_value_t = Limits::default().max_clients)]
    pub max_clients: usize,
    /// Largest message a client may send, bytes.
    #[arg(long, default_value_t = Limits::default().max_frame_bytes)]
    pub max_frame_bytes: usize,
    /// Seconds without a message before a session is closed.
    #[arg(long, default_value_t = Limits::default().idle_timeout.as_secs())]
    pub idle_timeout_s: u64,
    /// Seconds a new connection has to send its stream header and Hello.
    #[arg(long, default_value_t = Limits::default().handshake_timeout.as_secs())]
    pub handshake_timeout_s: u64,
    /// Connections from one IP address that may be in their handshake at once.
    #[arg(long, default_value_t = Limits::default().handshakes_per_ip)]
    pub handshakes_per_ip: usize,
    /// Sessions one IP address may hold (raise it behind a proxy, where every client has the
    /// proxy's address).
    #[arg(long, default_value_t = Limits::default().sessions_per_ip)]
    pub sessions_per_ip: usize,
    /// Models with more nodes than this are refined on the blocking pool, one refinement per
    /// core at a time; smaller ones on the session's own task.
    #[arg(long, default_value_t = Limits::default().inline_refine_max_nodes)]
    pub inline_refine_max_nodes: u64,
    /// Seconds a TCP frame may stay half-sent.
    #[arg(long, default_value_t = Limits::default().frame_timeout.as_secs())]
    pub frame_timeout_s: u64,
    /// Memory cap of one session's cut mirror, MiB.
    #[arg(long, default_value_t = Limits::default().session_memory_bytes >> 20)]
    pub session_memory_mib: usize,
    /// Views refined per second per session; more are coalesced to the newest.
    #[arg(long, default_value_t = Limits::default().views_per_sec)]
    pub views_per_sec: f64,
    /// Name sent in Welcome.
    #[arg(long, default_value = "cas-server")]
    pub name: String,
    /// TLS certificate chain (PEM), first the server's certificate: both listeners then
    /// speak TLS only (`tls://`, `https://`, `wss://`). Read again on SIGHUP.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM: PKCS#8, PKCS#1 or SEC1).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Require an access token in every Hello, signed with this key file (at least 32
    /// secret bytes; `cas-server token --key FILE` mints them). Off when absent.
    #[arg(long, value_name = "FILE")]
    pub token_key: Option<PathBuf>,
    /// Send every Update plain, even to clients that read packed ones (to measure what
    /// packing saves).
    #[arg(long)]
    pub plain_updates: bool,
}

impl ServeArgs {
    pub fn limits(&self) -> Limits {
        Limits {
            max_clients: self.max_clients,
            max_frame_bytes: self.max_frame_bytes.max(1),
            idle_timeout: Duration::from_secs(self.idle_timeout_s.max(1)),
            handshake_timeout: Duration::from_secs(self.handshake_timeout_s.max(1)),
            handshakes_per_ip: self.handshakes_per_ip.max(1),
            sessions_per_ip: self.sessions_per_ip.max(1),
            inline_refine_max_nodes: self.inline_refine_max_nodes,
            frame_timeout: Duration::from_secs(self.frame_timeout_s.max(1)),
            session_memory_bytes: self.session_memory_mib.saturating_mul(1 << 20),
            views_per_sec: self.views_per_sec,
            ..Limits::default()
        }
    }
}

/// Runs the server to completion (a signal), on its own multi-threaded runtime.
pub fn run_serve(args: ServeArgs) -> anyhow::Result<()> {
    if args.no_tcp && args.no_http {
        anyhow::bail!("--no-tcp and --no-http together leave nothing to serve");
    }
    let mut models = Vec::with_capacity(args.models.len());
    for path in &args.models {
        // Every LoadError names the archive's path.
        let entry = ModelEntry::load(path)?;
        tracing::info!(
            model = %entry.info.name,
            nodes = entry.info.nodes,
            input_points = entry.info.input_points,
            "model loaded"
        );
        models.push(entry);
    }
    let mut state = ServerState::new(
        args.name.clone(),
        models,
        args.limits(),
        args.static_dir.clone(),
    )?;
    state.packed_updates = !args.plain_updates;
    state.allowed_origins = args.allow_origins.clone();
    if let Some(path) = &args.token_key {
        state.tokens = Some(net::token::TokenKey::load(path)?);
    }
    if let (Some(cert), Some(key)) = (&args.tls_cert, &args.tls_key) {
        state.tls = Some(Arc::new(net::tls::TlsSource::load(cert, key)?));
    }
    let state = Arc::new(state);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        let tcp = match args.no_tcp {
            true => None,
            false => Some(bind(args.tcp, "TCP").await?),
        };
        let http = match args.no_http {
            true => None,
            false => Some(bind(args.http, "HTTP").await?),
        };
        if let Some(tls) = &state.tls {
            net::tls::reload_on_hangup(Arc::clone(tls));
        }
        let names: Vec<&str> = state.models().map(|m| m.info.name.as_str()).collect();
        println!("serving {} model(s): {}", names.len(), names.join(", "));
        if state.tokens.is_some() {
            println!("access tokens required (cas-server token --key FILE --model NAME)");
        }
        let secure = state.tls.is_some();
        let (http_scheme, ws_scheme, tcp_scheme) = match secure {
            true => ("https", "wss", "tls"),
            false => ("http", "ws", "tcp"),
        };
        if let Some(l) = &http {
            let addr = l.local_addr()?;
            println!("browser: {http_scheme}://{addr}/   WebSocket: {ws_scheme}://{addr}/ws");
        }
        if let Some(l) = &tcp {
            println!("TCP clients: {tcp_scheme}://{}", l.local_addr()?);
        }
        let metrics = match args.metrics_http {
            Some(addr) => Some(bind(addr, "metrics").await?),
            None => None,
        };
        if let Some(l) = &metrics {
            println!("metrics: http://{}/metrics", l.local_addr()?);
        }
        let listeners = Listeners { tcp, http, metrics };
        net::run(listeners, state, net::shutdown::signal()).await;
        anyhow::Ok(())
    })
}

async fn bind(addr: SocketAddr, what: &str) -> anyhow::Result<TcpListener> {
    TcpListener::bind(addr)
        .await
        .with_context(|| format!("binding the {what} listener on {addr}"))
}
