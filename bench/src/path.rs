//! `cas-bench path`: bytes per frame along a camera path (orbit, approach, fly-through; the
//! paths of `cas_client::camera_path`), each system keeping its state from frame to frame as a
//! viewer does: ours one session whose cut the server refines per frame (packed Updates;
//! frame 0 carries Welcome, ModelInfo and the initial Update), QSplat's group fetches and COPC's
//! chunk fetches of the nodes the new view needs and the viewer has not fetched yet.

use std::io::Write;
use std::path::PathBuf;

use cas_client::camera_path::{CameraPath, ModelFrame, UpAxis};
use cas_protocol::msg::UpAxisHint;
use cas_protocol::view::ViewGeometry;
use clap::Args;
use glam::DVec3;
use serde::Serialize;

use crate::copc::{CopcStream, POTREE_POINT_BUDGET};
use crate::ours::OursModel;
use crate::qsplat::QsStream;
use crate::sweep::{Systems, parse_size, shifted};

#[derive(Args, Debug, Clone)]
pub struct PathArgs {
    #[command(flatten)]
    pub systems: Systems,
    /// orbit:DIST,FRAMES, approach:FAR,NEAR,FRAMES or fly:DIST,FRAMES (bounding radii); the
    /// up axis comes from the model unless the spec names one.
    #[arg(long)]
    pub path: String,
    /// Write the rows here as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// One frame of the path.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PathRow {
    pub frame: u32,
    pub distance_radii: f32,
    pub ours_bytes: u64,
    pub ours_cut: usize,
    pub qsplat_bytes: Option<u64>,
    pub qsplat_cut: Option<usize>,
    pub copc_bytes: Option<u64>,
    pub copc_points: Option<u64>,
}

/// The path of `spec` for a model whose up axis the archive hints.
pub fn path_for(spec: &str, up: Option<UpAxisHint>) -> anyhow::Result<CameraPath> {
    let mut path = CameraPath::parse(spec)?;
    if !spec.contains("axis=") && up == Some(UpAxisHint::Z) {
        path.up = UpAxis::Z;
    }
    Ok(path)
}

pub fn run_path(args: &PathArgs) -> anyhow::Result<Vec<PathRow>> {
    let systems = &args.systems;
    let size = parse_size(&systems.size)?;
    let ours = OursModel::open(&systems.ours)?;
    let path = path_for(&args.path, ours.info().up)?;
    let offset = DVec3::from(ours.info().codec.quant.offset);
    let (qsplat, copc) = systems.open_peers()?;
    let (mut stream, first) = ours.open_stream()?;
    let mut pending = ours.startup_bytes()? + first.packed;
    let mut qs_stream = qsplat.as_ref().map(QsStream::new);
    let mut copc_stream = copc.as_ref().map(CopcStream::new);
    let model = ModelFrame::of(ours.info());
    let mut rows = Vec::with_capacity(path.frames as usize);
    for (frame, camera) in path.cameras(&model).enumerate() {
        let frame = frame as u32;
        let update = stream.view(camera, size)?;
        let mut row = PathRow {
            frame,
            distance_radii: path.distance_radii(frame),
            ours_bytes: pending + update.packed,
            ours_cut: stream.cut_len(),
            ..PathRow::default()
        };
        pending = 0;
        if let Some(qs) = qs_stream.as_mut() {
            let view = ViewGeometry::new(&shifted(&camera, offset, DVec3::ZERO), size);
            let u = qs.update(&view, systems.qsplat_px);
            row.qsplat_bytes = Some(u.new_bytes);
            row.qsplat_cut = Some(u.cut_nodes);
        }
        if let (Some(file), Some(cs)) = (&copc, copc_stream.as_mut()) {
            let view = ViewGeometry::new(&shifted(&camera, offset, file.local_offset()), size);
            let u = cs.update(&view, systems.copc_px, POTREE_POINT_BUDGET);
            row.copc_bytes = Some(u.new_bytes);
            row.copc_points = Some(u.points_visible);
        }
        rows.push(row);
    }
    Ok(rows)
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

pub fn write_csv(rows: &[PathRow], out: &mut impl Write) -> std::io::Result<()> {
    writeln!(
        out,
        "frame,distance_radii,ours_bytes,ours_cut,qsplat_bytes,qsplat_cut,copc_bytes,copc_points"
    )?;
    for r in rows {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{}",
            r.frame,
            r.distance_radii,
            r.ours_bytes,
            r.ours_cut,
            opt(r.qsplat_bytes),
            opt(r.qsplat_cut),
            opt(r.copc_bytes),
            opt(r.copc_points),
        )?;
    }
    Ok(())
}

/// Totals of a path: (ours, the peer's) bytes, the peer's `None` without one.
pub fn totals(rows: &[PathRow]) -> (u64, Option<u64>) {
    let ours = rows.iter().map(|r| r.ours_bytes).sum();
    let peer = rows
        .iter()
        .map(|r| r.qsplat_bytes.or(r.copc_bytes))
        .sum::<Option<u64>>();
    (ours, peer)
}
