//! Shared harness of the render tests: archives built once per test binary from real data,
//! an in-process server on loopback port 0 (its own tokio runtime on a thread, so the
//! blocking viewer client can drive it), the offscreen render of a converged cut, and the
//! reference image: the original input points z-buffer-splatted with the same camera (the
//! software splatter, 4 coverage samples, no shading).
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use cas_client::app::stream::StreamClient;
use cas_client::render::headless::HeadlessGpu;
use cas_client::render::orbit::{OrbitCamera, UpAxis};
use cas_client::render::software::{Splat, splat_points};
use cas_client::render::sync::sync_store;
use cas_client::render::{FrameStats, RenderSettings, RenderedImage};
use cas_protocol::msg::{Camera, ModelInfo};
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::import::{ImportOptions, import_paths};
use cas_server::net::{self, Limits, Listeners, ModelEntry, ServerState};
use glam::Vec3;

/// The built `cas-desktop` binary next to this test's target directory, if it is there.
pub fn desktop_binary() -> Option<PathBuf> {
    workspace_binary("cas-desktop")
}

/// The built `cas-bench` binary (`cargo build -p cas-bench`), if there is one.
pub fn bench_binary() -> Option<PathBuf> {
    workspace_binary("cas-bench")
}

/// The built `cas-server` binary, if there is one.
pub fn server_binary() -> Option<PathBuf> {
    workspace_binary("cas-server")
}

fn workspace_binary(name: &str) -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let bin = exe.parent()?.parent()?.join(name);
    bin.exists().then_some(bin)
}

/// `../shared/data/REL` from the workspace root, or `None` (with a note) when absent.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!("{} not found; skipping", p.display());
        None
    }
}

/// The project's small copy in data/ when present, else the shared file.
pub fn data_or_shared(local: &str, shared: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../data")
        .join(local);
    if p.exists() {
        Some(p)
    } else {
        shared_data(shared)
    }
}

/// A server streaming one archive built from `source`, on raw TCP and WebSocket.
pub struct RenderServer {
    pub addr: SocketAddr,
    /// The HTTP listener (WebSocket at `/ws`).
    pub http_addr: SocketAddr,
    _dir: tempfile::TempDir,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl RenderServer {
    /// Serves the statistical archive of `source` as `name`.
    pub fn start(name: &str, source: &Path) -> Self {
        Self::start_kind(name, source, false)
    }

    /// Serves the differential archive of the mesh `source` as `name`.
    pub fn start_differential(name: &str, source: &Path) -> Self {
        Self::start_kind(name, source, true)
    }

    fn start_kind(name: &str, source: &Path, differential: bool) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let archive = dir.path().join(format!("{name}.cas"));
        if differential {
            cas_server::cli::build_dp::build_dp_archive(
                &[source.to_path_buf()],
                &cas_server::dp::DpParams::default(),
                &archive,
                &NoProgress,
            )
            .expect("build DP archive");
        } else {
            let opts = BuildOptions {
                params: cas_server::sp::BuildParams::default(),
                import: ImportOptions::default(),
                point_map: false,
            };
            build_archive(&[source.to_path_buf()], &opts, &archive, &NoProgress)
                .expect("build archive");
        }
        let entry = ModelEntry::load(&archive).expect("load archive");
        let limits = Limits {
            views_per_sec: 10_000.0,
            view_burst: 100.0,
            ..Limits::default()
        };
        let state =
            Arc::new(ServerState::new("render-test", vec![entry], limits, None).expect("state"));
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                let tcp = tokio::net::TcpListener::bind("127.0.0.1:0")
                    .await
                    .expect("bind");
                let http = tokio::net::TcpListener::bind("127.0.0.1:0")
                    .await
                    .expect("bind");
                let addrs = (
                    tcp.local_addr().expect("addr"),
                    http.local_addr().expect("addr"),
                );
                addr_tx.send(addrs).expect("send addr");
                let listeners = Listeners {
                    tcp: Some(tcp),
                    http: Some(http),
                    ..Listeners::default()
                };
                net::run(listeners, state, async move {
                    let _ = stopped.await;
                })
                .await;
            });
        });
        let (addr, http_addr) = addr_rx
            .recv_timeout(Duration::from_secs(30))
            .expect("server address");
        RenderServer {
            addr,
            http_addr,
            _dir: dir,
            stop: Some(stop),
            thread: Some(thread),
        }
    }

    pub fn url(&self) -> String {
        format!("tcp://{}", self.addr)
    }

    pub fn ws_url(&self) -> String {
        format!("ws://{}/ws", self.http_addr)
    }
}

impl Drop for RenderServer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The fitted camera of a model.
pub fn fitted_camera(info: &ModelInfo, up: UpAxis) -> Camera {
    OrbitCamera::fit_model(info, up).camera()
}

/// A client whose cut has converged for `camera`.
pub fn converged_client(
    server: &RenderServer,
    model: &str,
    camera: Option<Camera>,
    size: [u32; 2],
    up: UpAxis,
) -> (StreamClient, Camera) {
    let mut client = StreamClient::connect(&server.url(), "render-test").expect("connect");
    let info = client.open(model).expect("open").clone();
    let camera = camera.unwrap_or_else(|| fitted_camera(&info, up));
    client
        .converge(&camera, size, None, Duration::from_secs(300))
        .expect("converge");
    (client, camera)
}

/// The converged cut rendered on the GPU, or `None` without an adapter.
pub fn gpu_render(
    client: &StreamClient,
    camera: &Camera,
    size: [u32; 2],
    settings: &RenderSettings,
) -> Option<(RenderedImage, FrameStats)> {
    let mut gpu = match HeadlessGpu::new() {
        Ok(g) => g,
        Err(e) => {
            println!("no GPU adapter, skipping the GPU render: {e}");
            return None;
        }
    };
    let synced = sync_store(gpu.renderer.nodes(), client.session().expect("session"));
    assert!(synced.failed.is_empty(), "{:?}", synced.failed);
    Some(gpu.render_image(camera, size, settings).expect("render"))
}

/// The input points of `source` splatted with `camera`: `size_px` squares, colours from the
/// file (grey without).
pub fn reference_render(
    source: &Path,
    camera: &Camera,
    size: [u32; 2],
    size_px: f32,
) -> RenderedImage {
    let cloud = import_paths(
        &[source.to_path_buf()],
        &ImportOptions {
            compute_normals: false,
            ..Default::default()
        },
    )
    .expect("import");
    let splats: Vec<Splat> = cloud
        .positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let c = cloud.colors.as_ref().map_or([178, 178, 178], |c| c[i]);
            Splat {
                position: Vec3::from(*p),
                rgba: [c[0], c[1], c[2], 255],
                scale: 1.0,
            }
        })
        .collect();
    splat_points(&splats, camera, size, size_px, [0, 0, 0, 0], 4)
}

/// Writes an image for inspection under target/ (best effort).
pub fn keep(image: &RenderedImage, name: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/render-tests");
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = image.save_png(&dir.join(name));
    }
}
