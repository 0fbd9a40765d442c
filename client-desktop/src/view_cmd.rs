//! `cas-desktop view`: the native viewer window (eframe with the wgpu renderer). A file
//! argument is built if needed and served in process (`crate::local`); optional
//! `--server`/`--model` connect at start instead; `--exit-after-s` and `--screenshot` make
//! scripted runs (e.g. under Xvfb) possible.

use std::path::PathBuf;

use anyhow::anyhow;
use cas_client::app::viewer::{ViewerOptions, run};
use clap::Args;

/// Open the viewer window.
#[derive(Args, Debug, Clone)]
pub struct ViewArgs {
    /// A local file to show: a .cas archive, or a mesh or scan to build first (OBJ, OFF,
    /// PLY, PCD, LAS/LAZ/COPC, XYZ, a Stanford .conf; cached, so a second open is immediate).
    #[arg(value_name = "FILE", conflicts_with_all = ["server", "model"])]
    pub file: Option<PathBuf>,
    /// Server to connect to at start: tcp://HOST:PORT, HOST:PORT or ws://HOST:PORT/ws.
    #[arg(long)]
    pub server: Option<String>,
    /// Model to open at start.
    #[arg(long)]
    pub model: Option<String>,
    /// Close the window after this many seconds.
    #[arg(long)]
    pub exit_after_s: Option<f64>,
    /// Save the view as PNG when closing after --exit-after-s.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
}

pub fn main(args: &ViewArgs) -> anyhow::Result<()> {
    let pending = match &args.file {
        Some(path) => Some(crate::local::open(path, tokio::runtime::Handle::current())?),
        None => None,
    };
    run(ViewerOptions {
        server: args.server.clone(),
        model: args.model.clone(),
        exit_after_s: args.exit_after_s,
        screenshot_on_exit: args.screenshot.clone(),
        pending,
    })
    .map_err(|e| anyhow!("viewer: {e}"))
}
