//! `cas-desktop view FILE`: a local file shown without a separate server. A `.cas` archive is
//! served as it is; any other input the builder imports (a mesh, a scan) is first built into
//! a statistical-point archive in the user's cache folder, keyed by the file's path, size and
//! modification time, so opening it again is immediate. Building runs on its own thread while
//! the window is already open (its phases in the status line and as bars on stderr); the
//! model is then served in process on a loopback port and the viewer connects to it like any
//! other server.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::{Arc, Mutex, mpsc};

use anyhow::Context;
use cas_client::app::viewer::PendingServer;
use cas_server::cli::build::{BuildOptions, build_archive};
use cas_server::cli::progress::{Bars, PhaseProgress};
use cas_server::net::{Limits, Listeners, ModelEntry, ServerState};

/// Starts making `path` servable; the viewer polls the result.
pub fn open(path: &Path, runtime: tokio::runtime::Handle) -> anyhow::Result<Rc<PendingServer>> {
    anyhow::ensure!(path.is_file(), "{} is not a file", path.display());
    if !is_archive(path) {
        // An unknown format is said before the window opens.
        cas_server::import::Format::from_path(path)?;
    }
    let status = Arc::new(Mutex::new(format!("opening {}…", path.display())));
    let (tx, ready) = mpsc::channel();
    let (path, shown) = (path.to_path_buf(), Arc::clone(&status));
    std::thread::Builder::new()
        .name("local model".into())
        .spawn(move || {
            let result = serve(&path, &shown, &runtime).map_err(|e| format!("{e:#}"));
            // The viewer may have closed already; nobody is left to tell.
            let _ = tx.send(result);
        })
        .context("starting the local build thread")?;
    Ok(Rc::new(PendingServer { status, ready }))
}

/// Builds (or finds) the archive, serves it on a loopback port; returns (address, model).
fn serve(
    path: &Path,
    status: &Arc<Mutex<String>>,
    runtime: &tokio::runtime::Handle,
) -> anyhow::Result<(String, String)> {
    let archive = if is_archive(path) {
        path.to_path_buf()
    } else {
        cached_build(path, status)?
    };
    set(status, format!("loading {}…", archive.display()));
    let entry = ModelEntry::load(&archive)?;
    let model = entry.info.name.clone();
    let state = ServerState::new("cas-desktop (local)", vec![entry], Limits::default(), None)?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .context("binding a loopback port")?;
    let address = format!("tcp://{}", listener.local_addr()?);
    let listeners = Listeners {
        tcp: Some(listener),
        http: None,
        ..Listeners::default()
    };
    // Serves until the process ends with the window.
    runtime.spawn(cas_server::net::run(
        listeners,
        Arc::new(state),
        std::future::pending::<()>(),
    ));
    tracing::info!(%address, model, "serving the local file");
    Ok((address, model))
}

fn is_archive(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("cas"))
}

fn set(status: &Mutex<String>, text: String) {
    if let Ok(mut s) = status.lock() {
        *s = text;
    }
}

/// The cached archive of `input`, built first if there is none for this version of the file.
fn cached_build(input: &Path, status: &Arc<Mutex<String>>) -> anyhow::Result<PathBuf> {
    let meta = std::fs::metadata(input).with_context(|| format!("reading {}", input.display()))?;
    let canonical = input.canonicalize().unwrap_or_else(|_| input.to_path_buf());
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    (canonical.as_os_str(), meta.len(), meta.modified().ok()).hash(&mut hasher);
    let stem = input
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .unwrap_or("model");
    let dir = cache_dir();
    // The model is named after the stem; the key lives in the folder so the name stays clean.
    let folder = dir.join(format!("{stem}-{:016x}", hasher.finish()));
    let archive = folder.join(format!("{stem}.cas"));
    if archive.is_file() {
        return Ok(archive);
    }
    std::fs::create_dir_all(&folder).with_context(|| format!("creating {}", folder.display()))?;
    let partial = folder.join(format!("{stem}.cas.partial"));
    let progress = StatusProgress {
        file: input.display().to_string(),
        status: Arc::clone(status),
        bars: Bars::new(),
        phase: Mutex::new(String::new()),
    };
    let options = BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    build_archive(&[input.to_path_buf()], &options, &partial, &progress)
        .with_context(|| format!("building {}", input.display()))?;
    // Renamed only when whole, so an interrupted build is never taken for a finished one.
    std::fs::rename(&partial, &archive)
        .with_context(|| format!("moving the archive to {}", archive.display()))?;
    Ok(archive)
}

/// `$XDG_CACHE_HOME/cas-viewer`, `~/.cache/cas-viewer`, or the temporary folder.
fn cache_dir() -> PathBuf {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    base.join("cas-viewer")
}

/// The build's phases in the viewer's status line and as bars on stderr.
struct StatusProgress {
    file: String,
    status: Arc<Mutex<String>>,
    bars: Bars,
    phase: Mutex<String>,
}

impl PhaseProgress for StatusProgress {
    fn begin(&self, phase: &str, total: Option<u64>) {
        self.bars.begin(phase, total);
        if let Ok(mut p) = self.phase.lock() {
            phase.clone_into(&mut p);
        }
        set(&self.status, format!("building {}: {phase}…", self.file));
    }

    fn update(&self, done: u64, total: u64) {
        self.bars.update(done, total);
        let phase = self.phase.lock().map(|p| p.clone()).unwrap_or_default();
        let percent = done.saturating_mul(100).checked_div(total).unwrap_or(0);
        set(
            &self.status,
            format!("building {}: {phase} {percent} %", self.file),
        );
    }

    fn end(&self) {
        self.bars.end();
    }
}
