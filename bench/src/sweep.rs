//! `cas-bench sweep`: the distance sweep of the bandwidth comparison (thesis Fig 6.5b/c, 6.6).
//! For each eye distance (in bounding radii, straight on along the model's front axis, the
//! probe's camera), the bytes each system sends to converge for that view from scratch and
//! from the previous step, and the nodes in its cut:
//!
//! * **ours**: Welcome + ModelInfo + the initial Update + the view's Update, framed, plain and
//!   packed (`crate::ours`);
//! * **QSplat**: the real `.qs` file fetched group by group, refined while a node's sphere
//!   projects above `--qsplat-px` in diameter (`crate::qsplat::stream`);
//! * **COPC**: a Potree-style viewer over a real `.copc.laz` (`crate::copc::stream`).
//!
//! The three share one world-space camera: ours is model-local (world − the archive's
//! offset); the peers' frames are converted through world coordinates in f64.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use cas_client::camera_path::{CameraPath, ModelFrame, PathKind, UpAxis};
use cas_protocol::msg::{Camera, UpAxisHint};
use cas_protocol::view::ViewGeometry;
use clap::Args;
use glam::{DVec3, Vec3};
use serde::Serialize;

use crate::copc::{CopcFile, CopcStream, POTREE_POINT_BUDGET};
use crate::fidelity::{Fidelity, Reference, compare, render_copc, render_ours, render_qsplat};
use crate::ours::OursModel;
use crate::qsplat::stream::DEFAULT_THRESHOLD_PX;
use crate::qsplat::{QsModel, QsStream};

/// The thesis sweep's default distances, in bounding radii.
pub const DEFAULT_DISTANCES: &str = "1.5,2,3,4,6,8,12,16,24,32,48";

/// COPC's default threshold: a node's children are fetched while its spacing projects above
/// this many pixels.
pub const DEFAULT_COPC_PX: f32 = 2.0;

/// The systems a measurement compares in one window: our archive and the real peer files of
/// the same model, with the peers' refinement thresholds.
#[derive(Args, Debug, Clone)]
pub struct Systems {
    /// Our archive (.cas).
    #[arg(long, value_name = "FILE")]
    pub ours: PathBuf,
    /// A real QSplat file of the same model.
    #[arg(long, value_name = "FILE")]
    pub qsplat: Option<PathBuf>,
    /// A real COPC file of the same model.
    #[arg(long, value_name = "FILE")]
    pub copc: Option<PathBuf>,
    /// Viewport, WxH pixels.
    #[arg(long, default_value = "1024x1024")]
    pub size: String,
    /// QSplat refines a node whose sphere projects above this diameter (our split rule is
    /// α¹ > 2 px, a radius).
    #[arg(long, default_value_t = DEFAULT_THRESHOLD_PX)]
    pub qsplat_px: f32,
    /// COPC fetches a node's children while its spacing projects above this many pixels.
    #[arg(long, default_value_t = DEFAULT_COPC_PX)]
    pub copc_px: f32,
}

impl Systems {
    /// The systems at the peers' default thresholds.
    pub fn new(
        ours: PathBuf,
        qsplat: Option<PathBuf>,
        copc: Option<PathBuf>,
        size: &str,
    ) -> Systems {
        Systems {
            ours,
            qsplat,
            copc,
            size: size.into(),
            qsplat_px: DEFAULT_THRESHOLD_PX,
            copc_px: DEFAULT_COPC_PX,
        }
    }

    /// The peer files, read.
    pub fn open_peers(&self) -> anyhow::Result<(Option<QsModel>, Option<CopcFile>)> {
        let qsplat = match &self.qsplat {
            Some(p) => Some(QsModel::open(p).with_context(|| format!("reading {}", p.display()))?),
            None => None,
        };
        let copc = match &self.copc {
            Some(p) => Some(CopcFile::open(p).with_context(|| format!("reading {}", p.display()))?),
            None => None,
        };
        Ok((qsplat, copc))
    }
}

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    #[command(flatten)]
    pub systems: Systems,
    /// Eye distances from the model centre, in bounding radii, comma-separated.
    #[arg(long, default_value = DEFAULT_DISTANCES)]
    pub distances: String,
    /// The input (a mesh, or a point cloud such as the COPC file itself): also render every
    /// view from it as the reference and measure each system's image against it (PSNR, SSIM,
    /// silhouette IoU, holes); a point cloud is compared unlit.
    #[arg(long, value_name = "MESH")]
    pub reference: Option<PathBuf>,
    /// With --reference: also write each distance's images (reference, ours, QSplat) here.
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// Write the rows here as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// One distance of the sweep.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SweepRow {
    pub distance_radii: f32,
    pub ours_scratch_plain: u64,
    pub ours_scratch_packed: u64,
    pub ours_step_plain: u64,
    pub ours_step_packed: u64,
    pub ours_startup: u64,
    pub ours_initial_packed: u64,
    pub ours_cut: usize,
    pub ours_splits: u32,
    pub qsplat_scratch: Option<u64>,
    pub qsplat_step: Option<u64>,
    pub qsplat_cut: Option<usize>,
    pub copc_scratch: Option<u64>,
    pub copc_step: Option<u64>,
    pub copc_points: Option<u64>,
    pub ours_fidelity: Option<Fidelity>,
    pub qsplat_fidelity: Option<Fidelity>,
    /// With a reference: points our frame drew and the software renderer's time for it.
    pub ours_points: Option<u64>,
    pub ours_frame_ms: Option<f64>,
    /// With a reference: QSplat's splats and the same renderer's time for them.
    pub qsplat_splats: Option<u64>,
    pub qsplat_frame_ms: Option<f64>,
    /// With a point-cloud reference: the COPC viewer's frame against it, and its time.
    pub copc_fidelity: Option<Fidelity>,
    pub copc_frame_ms: Option<f64>,
}

pub fn parse_distances(text: &str) -> anyhow::Result<Vec<f32>> {
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<f32>()
                .ok()
                .filter(|d| d.is_finite() && *d > 0.0)
                .with_context(|| format!("distance {s:?} is not a positive number"))
        })
        .collect()
}

/// The viewer tools' `WxH` (sides 1..=16384), for the bench's commands.
pub fn parse_size(text: &str) -> anyhow::Result<[u32; 2]> {
    cas_client::cli::parse_size(text).map_err(anyhow::Error::msg)
}

/// The probe's camera at `distance_radii` (frame 0 of an orbit: straight on along the
/// model's front axis).
pub fn camera_at(info: &cas_protocol::msg::ModelInfo, distance_radii: f32) -> Camera {
    let up = match info.up {
        Some(UpAxisHint::Z) => UpAxis::Z,
        _ => UpAxis::Y,
    };
    let path = CameraPath {
        kind: PathKind::Orbit { distance_radii },
        frames: 1,
        up,
    };
    path.camera(0, &ModelFrame::of(info))
}

/// `camera` moved from our local frame into a peer's (`peer_local = world − peer_offset`).
pub(crate) fn shifted(camera: &Camera, ours_offset: DVec3, peer_offset: DVec3) -> Camera {
    let shift = |p: [f32; 3]| -> [f32; 3] {
        (Vec3::from(p).as_dvec3() + ours_offset - peer_offset)
            .as_vec3()
            .to_array()
    };
    Camera {
        eye: shift(camera.eye),
        target: shift(camera.target),
        ..*camera
    }
}

pub fn run_sweep(args: &SweepArgs) -> anyhow::Result<Vec<SweepRow>> {
    let systems = &args.systems;
    let distances = parse_distances(&args.distances)?;
    let size = parse_size(&systems.size)?;
    let ours = OursModel::open(&systems.ours)?;
    let offset = DVec3::from(ours.info().codec.quant.offset);
    let startup = ours.startup_bytes()?;
    let (qsplat, copc) = systems.open_peers()?;
    let reference = match &args.reference {
        Some(p) => Some(Reference::open(p)?),
        None => None,
    };
    // One LAZ decoder for every distance's COPC frame (it re-reads the file's EVLRs).
    let mut copc_decoder = match (&copc, &reference) {
        (Some(file), Some(_)) => Some(file.decoder()?),
        _ => None,
    };
    let (mut stepping, first) = ours.open_stream()?;
    let mut step_plain = startup + first.plain;
    let mut step_packed = startup + first.packed;
    let mut qs_stepping = qsplat.as_ref().map(QsStream::new);
    let mut copc_stepping = copc.as_ref().map(CopcStream::new);
    let mut rows = Vec::new();
    for &d in &distances {
        let camera = camera_at(ours.info(), d);
        let (mut fresh, fresh_first) = ours.open_stream()?;
        let scratch = fresh.view(camera, size)?;
        let step = stepping.view(camera, size)?;
        let mut row = SweepRow {
            distance_radii: d,
            ours_scratch_plain: startup + fresh_first.plain + scratch.plain,
            ours_scratch_packed: startup + fresh_first.packed + scratch.packed,
            ours_step_plain: step_plain + step.plain,
            ours_step_packed: step_packed + step.packed,
            ours_startup: startup,
            ours_initial_packed: fresh_first.packed,
            ours_cut: fresh.cut_len(),
            ours_splits: fresh_first.splits + scratch.splits,
            ..SweepRow::default()
        };
        (step_plain, step_packed) = (0, 0);
        let reference_image = reference.as_ref().map(|r| r.render(&camera, size));
        let save = |image: &cas_client::render::RenderedImage, system: &str| {
            args.images.as_ref().map_or(Ok(()), |dir| {
                std::fs::create_dir_all(dir)?;
                image
                    .save_png(&dir.join(format!("d{d}-{system}.png")))
                    .map_err(anyhow::Error::from)
            })
        };
        if let Some(reference_image) = &reference_image {
            let settings = reference
                .as_ref()
                .map(Reference::settings)
                .unwrap_or_default();
            let drawn = render_ours(fresh.session(), &camera, size, &settings);
            row.ours_fidelity = compare(&drawn.image, reference_image);
            row.ours_points = Some(drawn.points);
            row.ours_frame_ms = Some(drawn.frame_ms);
            save(reference_image, "reference")?;
            save(&drawn.image, "ours")?;
        }
        if let (Some(model), Some(stream)) = (&qsplat, qs_stepping.as_mut()) {
            // QSplat files keep the mesh's own coordinates.
            let view = ViewGeometry::new(&shifted(&camera, offset, DVec3::ZERO), size);
            let mut drawn = Vec::new();
            let scratch = QsStream::new(model).update_with(&view, systems.qsplat_px, |s| {
                drawn.push((s.node, s.diameter_px));
            });
            row.qsplat_scratch = Some(scratch.new_bytes);
            row.qsplat_cut = Some(scratch.cut_nodes);
            row.qsplat_step = Some(stream.update(&view, systems.qsplat_px).new_bytes);
            if let Some(reference_image) = &reference_image {
                let splatted = render_qsplat(model, &drawn, offset, &camera, size);
                row.qsplat_fidelity = compare(&splatted.image, reference_image);
                row.qsplat_splats = Some(splatted.points);
                row.qsplat_frame_ms = Some(splatted.frame_ms);
                save(&splatted.image, "qsplat")?;
            }
        }
        if let (Some(file), Some(stream)) = (&copc, copc_stepping.as_mut()) {
            let view = ViewGeometry::new(&shifted(&camera, offset, file.local_offset()), size);
            let mut fresh = CopcStream::new(file);
            let scratch = fresh.update(&view, systems.copc_px, POTREE_POINT_BUDGET);
            if let (Some(reference_image), Some(decoder)) = (&reference_image, &mut copc_decoder) {
                // Sorted: the held set's order varies from run to run, and so would the
                // order of equal-depth splats.
                let mut keys: Vec<_> = fresh.held_chunks().collect();
                keys.sort_unstable();
                let drawn = render_copc(file, decoder, &keys, offset, &camera, size)?;
                row.copc_fidelity = compare(&drawn.image, reference_image);
                row.copc_frame_ms = Some(drawn.frame_ms);
                save(&drawn.image, "copc")?;
            }
            row.copc_scratch = Some(scratch.new_bytes);
            row.copc_points = Some(scratch.points_visible);
            row.copc_step = Some(
                stream
                    .update(&view, systems.copc_px, POTREE_POINT_BUDGET)
                    .new_bytes,
            );
        }
        rows.push(row);
    }
    Ok(rows)
}

fn fidelity_csv(f: Option<Fidelity>) -> String {
    f.map_or_else(
        || ",,,".into(),
        |f| {
            format!(
                "{:.3},{:.4},{:.4},{:.5}",
                f.psnr_db, f.ssim, f.silhouette_iou, f.hole_fraction
            )
        },
    )
}

fn ms(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.1}")).unwrap_or_default()
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

pub fn write_csv(rows: &[SweepRow], out: &mut impl Write) -> std::io::Result<()> {
    writeln!(
        out,
        "distance_radii,ours_scratch_plain,ours_scratch_packed,ours_step_plain,ours_step_packed,\
         ours_startup,ours_initial_packed,ours_cut,ours_splits,qsplat_scratch,qsplat_step,qsplat_cut,copc_scratch,copc_step,copc_points,\
         ours_psnr_db,ours_ssim,ours_iou,ours_holes,qsplat_psnr_db,qsplat_ssim,qsplat_iou,qsplat_holes,\
         ours_points,ours_frame_ms,qsplat_splats,qsplat_frame_ms,\
         copc_psnr_db,copc_ssim,copc_iou,copc_holes,copc_frame_ms"
    )?;
    for r in rows {
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.distance_radii,
            r.ours_scratch_plain,
            r.ours_scratch_packed,
            r.ours_step_plain,
            r.ours_step_packed,
            r.ours_startup,
            r.ours_initial_packed,
            r.ours_cut,
            r.ours_splits,
            opt(r.qsplat_scratch),
            opt(r.qsplat_step),
            opt(r.qsplat_cut),
            opt(r.copc_scratch),
            opt(r.copc_step),
            opt(r.copc_points),
            fidelity_csv(r.ours_fidelity),
            fidelity_csv(r.qsplat_fidelity),
            opt(r.ours_points),
            ms(r.ours_frame_ms),
            opt(r.qsplat_splats),
            ms(r.qsplat_frame_ms),
            fidelity_csv(r.copc_fidelity),
            ms(r.copc_frame_ms),
        )?;
    }
    Ok(())
}

/// A human-readable table: KB from scratch per system and our packed bytes over the peer's.
pub fn print_table(rows: &[SweepRow], out: &mut impl Write) -> std::io::Result<()> {
    writeln!(
        out,
        "{:>6} {:>10} {:>10} {:>8} {:>10} {:>7} {:>10} {:>7}",
        "d", "plain KB", "packed KB", "cut", "QSplat KB", "ratio", "COPC KB", "ratio"
    )?;
    let kb = |b: u64| b as f64 / 1000.0;
    let ratio = |ours: u64, peer: Option<u64>| match peer {
        Some(p) if p > 0 => format!("{:.2}", ours as f64 / p as f64),
        _ => String::new(),
    };
    for r in rows {
        writeln!(
            out,
            "{:>6} {:>10.1} {:>10.1} {:>8} {:>10} {:>7} {:>10} {:>7}",
            r.distance_radii,
            kb(r.ours_scratch_plain),
            kb(r.ours_scratch_packed),
            r.ours_cut,
            r.qsplat_scratch
                .map(|b| format!("{:.1}", kb(b)))
                .unwrap_or_default(),
            ratio(r.ours_scratch_packed, r.qsplat_scratch),
            r.copc_scratch
                .map(|b| format!("{:.1}", kb(b)))
                .unwrap_or_default(),
            ratio(r.ours_scratch_packed, r.copc_scratch),
        )?;
    }
    let sum = |f: &dyn Fn(&SweepRow) -> Option<u64>| -> Option<u64> {
        rows.iter().map(f).sum::<Option<u64>>()
    };
    let ours_plain = sum(&|r| Some(r.ours_scratch_plain)).unwrap_or(0);
    let ours_packed = sum(&|r| Some(r.ours_scratch_packed)).unwrap_or(0);
    let qs = sum(&|r| r.qsplat_scratch);
    let copc = sum(&|r| r.copc_scratch);
    writeln!(
        out,
        "{:>6} {:>10.1} {:>10.1} {:>8} {:>10} {:>7} {:>10} {:>7}",
        "sum",
        kb(ours_plain),
        kb(ours_packed),
        "",
        qs.map(|b| format!("{:.1}", kb(b))).unwrap_or_default(),
        ratio(ours_packed, qs),
        copc.map(|b| format!("{:.1}", kb(b))).unwrap_or_default(),
        ratio(ours_packed, copc),
    )
}
