//! Shared by the streaming end-to-end tests: real archives built once per test run through the
//! library pipeline (import → tree → codebooks → encode → archive → open), camera sequences,
//! and the checks every update must pass against the server's mirror.

#![allow(dead_code)]

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::session::ClientSession;
use cas_protocol::NodeId;
use cas_protocol::msg::{Camera, Update, View, ViewMode};
use cas_protocol::view::{Refinement, ViewGeometry};
use cas_server::archive::Archive;
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::NoProgress;
use cas_server::cut::{CutMirror, ServedModel};

/// A real model the tests stream.
#[derive(Clone, Copy, Debug)]
pub struct Model {
    pub name: &'static str,
    /// Inside the project's `data/` folder, tried first.
    pub local: Option<&'static str>,
    /// Inside `../shared/data`.
    pub shared: &'static str,
    /// `axis=z` for z-up scans.
    pub axis: &'static str,
    /// `Some(samples per patch side)` builds differential points (patch files use the
    /// count; meshes ignore it) instead of statistical points.
    pub differential: Option<u32>,
}

pub const BUNNY: Model = Model {
    name: "bunny",
    local: Some("bunny.obj"),
    shared: "meshes/bunny.obj",
    axis: "",
    differential: None,
};
pub const LION: Model = Model {
    name: "lion-takanawa",
    local: None,
    shared: "lidar/lion-takanawa.copc.laz",
    axis: ",axis=z",
    differential: None,
};
/// Differential points of the bunny mesh.
pub const BUNNY_DP: Model = Model {
    name: "bunny-dp",
    local: Some("bunny.obj"),
    shared: "meshes/bunny.obj",
    axis: "",
    differential: Some(0),
};
/// Differential points of the Utah teapot's patches, 24 × 24 samples per patch (the thesis
/// uses 70 × 70; fewer keeps the debug-build simplification of the tests short).
pub const TEAPOT_DP: Model = Model {
    name: "teapot-dp",
    local: None,
    shared: "patches/teapot.bpt",
    axis: ",axis=z",
    differential: Some(24),
};

pub const VIEWPORT: [u32; 2] = [1024, 1024];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn input_path(model: &Model) -> Option<PathBuf> {
    let local = model.local.map(|f| repo_root().join("data").join(f));
    let shared = repo_root().join("../shared/data").join(model.shared);
    local.into_iter().chain([shared]).find(|p| p.exists())
}

/// Built archives of this test run, by model name (the temp dir lives as long as the process).
fn archive_dir() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("temp dir"))
        .path()
}

/// Per-model values made once per test run, by model name.
type Registry<T> = OnceLock<Mutex<Vec<(&'static str, T)>>>;

/// The archive of `model`, built on first use; `None` (with a note) when its input is absent.
pub fn archive_path(model: &Model) -> Option<PathBuf> {
    static BUILT: Registry<PathBuf> = OnceLock::new();
    let built = BUILT.get_or_init(|| Mutex::new(Vec::new()));
    // One build at a time: the tests of one binary share the machine.
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = built.iter().find(|(n, _)| *n == model.name) {
        return Some(p.clone());
    }
    let Some(input) = input_path(model) else {
        println!("{}: input {} not found; skipping", model.name, model.shared);
        return None;
    };
    let out = archive_dir().join(format!("{}.cas", model.name));
    if let Some(patch_samples) = model.differential {
        let params = cas_server::dp::DpParams {
            patch_samples,
            ..cas_server::dp::DpParams::default()
        };
        cas_server::cli::build_dp::build_dp_archive(&[input], &params, &out, &NoProgress)
            .expect("build DP archive");
        built.push((model.name, out.clone()));
        return Some(out);
    }
    let options = BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    build_archive(&[input], &options, &out, &NoProgress).expect("build archive");
    built.push((model.name, out.clone()));
    Some(out)
}

/// The served form of `model`, loaded once.
pub fn served(model: &Model) -> Option<Arc<ServedModel>> {
    static LOADED: Registry<Arc<ServedModel>> = OnceLock::new();
    let path = archive_path(model)?;
    let loaded = LOADED.get_or_init(|| Mutex::new(Vec::new()));
    let mut loaded = loaded.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, m)) = loaded.iter().find(|(n, _)| *n == model.name) {
        return Some(Arc::clone(m));
    }
    let archive = Archive::open(&path).expect("open archive");
    let served = Arc::new(ServedModel::from_archive(model.name, &archive).expect("serve"));
    loaded.push((model.name, Arc::clone(&served)));
    Some(served)
}

/// Approach, orbit and retreat, one after the other.
pub fn sequence(model: &Model, served: &ServedModel, frames: u32) -> Vec<Camera> {
    let frame = ModelFrame::of(&served.info());
    let specs = [
        format!("approach:5,1.1,{frames}{}", model.axis),
        format!("orbit:1.1,{frames}{}", model.axis),
        format!("approach:1.1,5,{frames}{}", model.axis),
    ];
    specs
        .iter()
        .flat_map(|s| {
            CameraPath::parse(s)
                .expect("path")
                .cameras(&frame)
                .collect::<Vec<_>>()
        })
        .collect()
}

pub fn view(seq: u32, camera: Camera, mode: ViewMode, budget_bytes: Option<u32>) -> View {
    View {
        seq,
        camera,
        viewport_px: VIEWPORT,
        mode,
        budget_bytes,
    }
}

/// Every check an update must pass: the client's cut is the server's mirror, the client draws
/// exactly the mirror's unculled nodes, the §5.2.3 thresholds hold where the update says it
/// converged (and the budget was used up where it did not), and the payload kept the budget.
pub fn check_update(mirror: &CutMirror, session: &ClientSession, update: &Update, view: &View) {
    let model = mirror.model();
    assert_eq!(session.digest(), mirror.digest(), "digest");
    let server: HashSet<NodeId> = mirror.cut_ids().collect();
    let client: HashSet<NodeId> = session.cut().map(|(id, _)| id).collect();
    assert_eq!(
        client, server,
        "update {}: client cut differs from the mirror",
        update.seq
    );

    let g = ViewGeometry::new(&view.camera, view.viewport_px);
    let server_visible = server
        .iter()
        .filter(|id| g.visibility(model.bounds(index(model, **id))).is_visible())
        .count();
    let split_bytes = if session.is_differential() {
        // A DP is drawn if its own patch is visible, a subset of its subtree's bounds, which
        // is what the server culls by.
        let drawn = session.visible_dps(&view.camera, view.viewport_px);
        for n in &drawn {
            assert!(
                g.visibility(model.bounds(index(model, n.id))).is_visible(),
                "drawn {:?} is culled by the server",
                n.id
            );
        }
        assert!(drawn.len() <= server_visible);
        assert_eq!(session.cut_dps().count(), server.len(), "every DP decodes");
        // Two 15-byte records, each in its own group with a count byte and colour.
        2 * (cas_protocol::dp::DP_MAX_RECORD_BYTES + 4)
    } else {
        let drawn = session.visible_nodes(&view.camera, view.viewport_px);
        for n in &drawn.nodes {
            assert!(
                g.visibility(model.bounds(index(model, n.id))).is_visible(),
                "drawn {:?} is culled",
                n.id
            );
        }
        assert_eq!(
            drawn.nodes.len(),
            server_visible,
            "client and server disagree on visibility"
        );
        2 * model.record_len()
    };
    if let Some(budget) = view.budget_bytes {
        assert!(
            update.payload_bytes() <= budget as usize + split_bytes,
            "budget exceeded"
        );
        if !update.converged {
            assert!(
                update.payload_bytes() >= budget as usize,
                "stopped short of the budget"
            );
        }
    }
    if update.converged {
        assert_thresholds(mirror, view);
    }
}

fn index(model: &ServedModel, id: NodeId) -> u32 {
    model.index_of(id).expect("cut node in the model")
}

/// No visible inner node above 2 px; no pair both culled or under 1 px whose parent would not
/// be split right back (in on-demand mode, only nodes touching the window are held to it).
pub fn assert_thresholds(mirror: &CutMirror, view: &View) {
    let model = mirror.model();
    let g = ViewGeometry::new(&view.camera, view.viewport_px);
    let in_scope = |i: u32| match view.mode {
        ViewMode::ViewDependent => true,
        ViewMode::OnDemand { window_px } => g.sphere_touches_window(model.bounds(i), window_px),
    };
    let cut: Vec<u32> = mirror.cut_indices().collect();
    for &i in &cut {
        let large = matches!(g.refinement(model.bounds(i)), Refinement::Large { .. });
        assert!(
            !(large && in_scope(i) && model.first_child(i).is_some()),
            "{:?} is over 2 px after a converged update",
            model.node_id(i)
        );
    }
    for pair in cut.windows(2) {
        let (l, r) = (pair[0], pair[1]);
        let Some(p) = model.parent(l) else { continue };
        if model.parent(r) != Some(p) || !(in_scope(l) && in_scope(r)) {
            continue;
        }
        let mergeable = |i| g.refinement(model.bounds(i)).is_mergeable();
        let parent_large = matches!(g.refinement(model.bounds(p)), Refinement::Large { .. });
        assert!(
            !(mergeable(l) && mergeable(r) && !parent_large),
            "{:?} and its sibling should have merged",
            model.node_id(l)
        );
    }
}

/// Runs `state` on loopback port 0 (TCP and HTTP) until the returned sender is dropped or
/// fires; returns the TCP and HTTP addresses.
pub async fn spawn_server(
    state: Arc<cas_server::net::ServerState>,
) -> (
    std::net::SocketAddr,
    std::net::SocketAddr,
    tokio::sync::oneshot::Sender<()>,
) {
    let tcp = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind tcp");
    let http = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind http");
    let addrs = (
        tcp.local_addr().expect("addr"),
        http.local_addr().expect("addr"),
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let listeners = cas_server::net::Listeners {
        tcp: Some(tcp),
        http: Some(http),
        ..cas_server::net::Listeners::default()
    };
    tokio::spawn(cas_server::net::run(listeners, state, async move {
        let _ = stopped.await;
    }));
    (addrs.0, addrs.1, stop)
}
