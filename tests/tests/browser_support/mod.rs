//! Harness of the browser tests: finds node, the system Chromium, playwright-core and the
//! built web client (skipping with a note when one is missing, failing instead when
//! `CAS_BROWSER_REQUIRED=1`, as CI sets), serves a real archive and `client-web/dist` from an
//! in-process server that can be killed abruptly and brought back on the same port, and runs
//! `tests/browser/run.mjs`, handing its `EVENT:` lines to the caller and decoding its summary.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::Duration;

use cas_client::app::stream::StreamClient;
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::import::ImportOptions;
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use cas_web::report::PageReport;
use serde::Deserialize;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Everything a browser run needs.
#[derive(Debug)]
pub struct BrowserEnv {
    pub chromium: PathBuf,
    pub driver: PathBuf,
    pub dist: PathBuf,
}

/// The environment, or `None` (with a note) when something is missing here.
pub fn browser_env() -> Option<BrowserEnv> {
    let chromium = std::env::var_os("CAS_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    let driver = repo().join("tests/browser/run.mjs");
    let dist = repo().join("client-web/dist");
    let node_ok = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let missing = [
        (!node_ok).then(|| "node".to_owned()),
        (!chromium.exists()).then(|| format!("{} (apt-get install chromium)", chromium.display())),
        (!repo()
            .join("tests/browser/node_modules/playwright-core")
            .exists())
        .then(|| "playwright-core (npm ci in tests/browser)".to_owned()),
        (!dist.join("cas_web_bg.wasm").exists())
            .then(|| "client-web/dist (client-web/build.sh)".to_owned()),
    ];
    let missing: Vec<String> = missing.into_iter().flatten().collect();
    if missing.is_empty() {
        return Some(BrowserEnv {
            chromium,
            driver,
            dist,
        });
    }
    let note = format!("browser test skipped, missing: {}", missing.join(", "));
    if std::env::var("CAS_BROWSER_REQUIRED").is_ok_and(|v| v == "1") {
        panic!("{note} (CAS_BROWSER_REQUIRED=1)");
    }
    println!("{note}");
    None
}

/// One Chromium at a time: the machine's cores are few and each run is timing-sensitive.
pub fn one_browser() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The bunny archive, built once per test binary; `None` when its input is absent.
/// The bunny mesh the archive is built from (the bundled copy, else shared data).
pub fn bunny_mesh() -> Option<PathBuf> {
    let local = repo().join("data/bunny.obj");
    let shared = repo().join("../shared/data/meshes/bunny.obj");
    let found = [local, shared].into_iter().find(|p| p.exists());
    if found.is_none() {
        println!("bunny.obj not found in data/ or ../shared/data; skipping");
    }
    found
}

pub fn bunny_archive() -> Option<PathBuf> {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let source = bunny_mesh()?;
    let dir = DIR.get_or_init(|| tempfile::tempdir().expect("temp dir"));
    let archive = dir.path().join("bunny.cas");
    if !archive.exists() {
        let opts = BuildOptions {
            params: cas_server::sp::BuildParams::default(),
            import: ImportOptions::default(),
            point_map: false,
        };
        build_archive(&[source], &opts, &archive, &NoProgress).expect("build bunny archive");
    }
    Some(archive)
}

/// A server on loopback: HTTP (page + `/ws` + `/metrics`) and TCP, on fixed ports once bound.
pub struct WebServer {
    pub http: SocketAddr,
    pub tcp: SocketAddr,
    state: Arc<ServerState>,
    kill: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn state(archive: &Path, dist: &Path) -> ServerState {
    let entry = ModelEntry::load(archive).expect("load archive");
    let state = ServerState::new(
        "browser-test",
        vec![entry],
        Limits::default(),
        Some(dist.into()),
    );
    state.expect("server state")
}

impl WebServer {
    pub fn start(archive: &Path, dist: &Path) -> Self {
        Self::start_at(
            Arc::new(state(archive, dist)),
            "127.0.0.1:0".parse().expect("addr"),
            None,
        )
    }

    /// A server that needs access tokens signed with `key`.
    pub fn start_with_tokens(
        archive: &Path,
        dist: &Path,
        key: cas_server::net::token::TokenKey,
    ) -> Self {
        let mut state = state(archive, dist);
        state.tokens = Some(key);
        Self::start_at(Arc::new(state), "127.0.0.1:0".parse().expect("addr"), None)
    }

    fn start_at(state: Arc<ServerState>, http: SocketAddr, tcp: Option<SocketAddr>) -> Self {
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (kill, killed) = tokio::sync::oneshot::channel::<()>();
        let served = Arc::clone(&state);
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                let tcp_addr = tcp.unwrap_or_else(|| "127.0.0.1:0".parse().expect("addr"));
                let http = tokio::net::TcpListener::bind(http)
                    .await
                    .expect("bind http");
                let tcp = tokio::net::TcpListener::bind(tcp_addr)
                    .await
                    .expect("bind tcp");
                let addrs = (
                    http.local_addr().expect("addr"),
                    tcp.local_addr().expect("addr"),
                );
                addr_tx.send(addrs).expect("send addrs");
                let listeners = Listeners {
                    tcp: Some(tcp),
                    http: Some(http),
                    ..Listeners::default()
                };
                // Never resolves: the server only stops by being killed.
                let run = net::run(listeners, served, std::future::pending::<()>());
                tokio::select! {
                    _ = run => {}
                    _ = killed => {}
                }
            });
            // Drops every session task mid-flight: sockets close with no Bye, as on a crash.
            rt.shutdown_background();
        });
        let (http, tcp) = addr_rx
            .recv_timeout(Duration::from_secs(30))
            .expect("server up");
        WebServer {
            http,
            tcp,
            state,
            kill: Some(kill),
            thread: Some(thread),
        }
    }

    pub fn page_url(&self, query: &str) -> String {
        format!("http://{}/{query}", self.http)
    }

    pub fn tcp_url(&self) -> String {
        format!("tcp://{}", self.tcp)
    }

    /// A native client (over TCP) that has streamed `model` to the view a page reported last.
    pub fn native_client_at(&self, model: &str, page: &PageReport, name: &str) -> StreamClient {
        let camera = page.camera.expect("the page reports its camera");
        let mut client = StreamClient::connect(&self.tcp_url(), name).expect("connect");
        client.open(model).expect("open");
        client
            .converge(&camera, page.viewport_px, None, Duration::from_secs(120))
            .expect("converge");
        client
    }

    /// Stops the process's server abruptly (no Bye, no graceful close).
    pub fn kill(&mut self) {
        if let Some(k) = self.kill.take() {
            let _ = k.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// A fresh server (fresh metrics, no sessions) on the same ports.
    pub fn restart(&mut self, archive: &Path, dist: &Path) {
        self.kill();
        *self = Self::start_at(Arc::new(state(archive, dist)), self.http, Some(self.tcp));
    }

    /// A counter from `/metrics`.
    pub fn metric(&self, name: &str) -> u64 {
        let mut s = TcpStream::connect(self.http).expect("connect metrics");
        s.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
        write!(s, "GET /metrics HTTP/1.0\r\nHost: {}\r\n\r\n", self.http).expect("request");
        let mut body = String::new();
        s.read_to_string(&mut body).expect("metrics");
        body.lines()
            .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in /metrics"))
    }

    pub fn state(&self) -> &ServerState {
        &self.state
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The driver's `DRIVER:` summary.
#[derive(Debug, Deserialize)]
pub struct DriverSummary {
    pub results: Vec<PageReport>,
    pub steps: Vec<PageReport>,
    pub statuses: Vec<String>,
    pub console_errors: Vec<String>,
    pub page_errors: Vec<String>,
    pub messages: Vec<String>,
    pub failure: Option<String>,
    pub message: Option<String>,
    pub resumed: Option<PageReport>,
    pub screenshot: Option<String>,
    /// `window.casStats()` at the end of the run.
    pub stats: Option<PageReport>,
    pub elapsed_ms: u64,
}

impl DriverSummary {
    /// The last RESULT, after checking the run finished cleanly.
    pub fn last(&self) -> &PageReport {
        assert!(
            self.failure.is_none(),
            "driver failed: {:?}\n{self:#?}",
            self.failure
        );
        assert!(self.message.is_none(), "page message: {:?}", self.message);
        self.results.last().expect("at least one RESULT line")
    }
}

/// Runs the driver; `on_event(name, json)` sees each `EVENT:` line as it comes.
pub fn run_driver(
    env: &BrowserEnv,
    url: &str,
    gpu: &str,
    scenario: &str,
    screenshot: Option<&Path>,
    mut on_event: impl FnMut(&str, &str),
) -> DriverSummary {
    let mut cmd = Command::new("node");
    cmd.arg(&env.driver)
        .args([
            "--url",
            url,
            "--gpu",
            gpu,
            "--scenario",
            scenario,
            "--timeout-s",
            "300",
        ])
        .arg("--chromium")
        .arg(&env.chromium)
        .stdout(Stdio::piped());
    if let Some(path) = screenshot {
        cmd.arg("--screenshot").arg(path);
        // The whole page too, beside it (the README's picture comes from the WebGPU run).
        let page = path.with_file_name(format!(
            "page-{}",
            path.file_name()
                .map_or("shot.png".into(), |n| n.to_string_lossy())
        ));
        cmd.arg("--page-screenshot").arg(page);
    }
    let mut child = cmd.spawn().expect("start node");
    let stdout = child.stdout.take().expect("stdout");
    let mut summary = None;
    for line in BufReader::new(stdout).lines() {
        let line = line.expect("driver output");
        if let Some(rest) = line.strip_prefix("EVENT: ") {
            let (name, json) = rest.split_once(' ').unwrap_or((rest, "{}"));
            println!("driver event {name} {json}");
            on_event(name, json);
        } else if let Some(json) = line.strip_prefix("DRIVER: ") {
            summary = Some(serde_json::from_str::<DriverSummary>(json).expect("driver summary"));
        } else {
            println!("driver: {line}");
        }
    }
    let _ = child.wait();
    let summary = summary.expect("the driver printed no summary");
    for m in &summary.messages {
        println!("page console: {m}");
    }
    summary
}

/// Where the tests leave screenshots: `target/browser/`.
pub fn shot_path(name: &str) -> PathBuf {
    let dir = repo().join("target/browser");
    std::fs::create_dir_all(&dir).expect("screenshot dir");
    dir.join(name)
}

/// `image` composited over the page's view background, opaque, as a screenshot shows it.
pub fn over_page_background(image: &mut cas_client::render::RenderedImage) {
    let bg = cas_web::report::VIEW_BACKGROUND_RGB;
    for p in image.rgba.chunks_exact_mut(4) {
        let keep = 255 - u32::from(p[3]);
        for c in 0..3 {
            p[c] = (u32::from(p[c]) + (u32::from(bg[c]) * keep + 127) / 255).min(255) as u8;
        }
        p[3] = 255;
    }
}

/// A page screenshot as an image.
pub fn load_shot(path: &Path) -> cas_client::render::RenderedImage {
    let img = image::open(path).expect("screenshot").to_rgba8();
    cas_client::render::RenderedImage {
        width: img.width(),
        height: img.height(),
        rgba: img.into_raw(),
    }
}

/// The fraction of pixels that are not the page's view background.
pub fn covered_fraction(img: &cas_client::render::RenderedImage) -> f64 {
    let bg = cas_web::report::VIEW_BACKGROUND_RGB;
    cas_web::report::covered_pixels(&img.rgba, bg) as f64 / (img.width * img.height) as f64
}
