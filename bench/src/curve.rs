//! `cas-bench curve`: bytes against image fidelity at one eye distance, each system traced
//! over its own refinement threshold — the comparison at equal bytes (thesis Fig 6.5, issue
//! "fidelity per byte", item 4).
//!
//! * **ours**: the split threshold of §5.2.3 is fixed at α¹ > 2 px, and α¹ scales with the
//!   focal length in pixels, so refining for a viewport `s` times the window's size is exactly
//!   refining the window at 2/s px; the converged cut is then drawn in the real window.
//! * **QSplat**: its projected-diameter threshold is a parameter of the traversal.
//!
//! Each point converges from scratch (startup included) and is drawn and compared with the
//! mesh reference as in `crate::fidelity`.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use glam::DVec3;
use serde::Serialize;

use crate::fidelity::{Fidelity, Reference, compare, render_ours, render_qsplat};
use crate::ours::OursModel;
use crate::qsplat::{QsModel, QsStream};
use crate::sweep::{camera_at, parse_size, shifted};
use cas_protocol::view::ViewGeometry;

/// Viewport scales for ours: equivalent thresholds of 40 px down to 1 px (near views are
/// leaf-limited: their leaves stay above 2 px until the threshold is tens of pixels).
pub const DEFAULT_SCALES: &str = "0.05,0.07,0.1,0.14,0.2,0.28,0.4,0.56,0.8,1,1.4,2";
/// QSplat diameter thresholds, in pixels.
pub const DEFAULT_QSPLAT_PX: &str = "64,32,16,11,8,5.6,4,2.8,2,1.4,1";

#[derive(Args, Debug, Clone)]
pub struct CurveArgs {
    #[arg(long, value_name = "FILE")]
    pub ours: PathBuf,
    #[arg(long, value_name = "FILE")]
    pub qsplat: PathBuf,
    /// The input mesh (the reference image).
    #[arg(long, value_name = "MESH")]
    pub reference: PathBuf,
    /// Eye distance in bounding radii.
    #[arg(long, default_value_t = 4.0)]
    pub distance: f32,
    #[arg(long, default_value = "1024x1024")]
    pub size: String,
    /// Refinement viewport scales for ours (threshold 2/s px).
    #[arg(long, default_value = DEFAULT_SCALES)]
    pub scales: String,
    /// QSplat thresholds (projected diameter, px).
    #[arg(long, default_value = DEFAULT_QSPLAT_PX)]
    pub qsplat_px: String,
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// One operating point.
#[derive(Clone, Debug, Serialize)]
pub struct CurvePoint {
    pub system: &'static str,
    /// Ours: the equivalent split threshold α¹ in px (2/s); QSplat: its diameter threshold.
    pub threshold_px: f32,
    pub bytes: u64,
    pub fidelity: Fidelity,
}

fn numbers(text: &str) -> anyhow::Result<Vec<f32>> {
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
                .with_context(|| format!("{s:?} is not a positive number"))
        })
        .collect()
}

pub fn run_curve(args: &CurveArgs) -> anyhow::Result<Vec<CurvePoint>> {
    let size = parse_size(&args.size)?;
    let ours = OursModel::open(&args.ours)?;
    let qsplat = QsModel::open(&args.qsplat)
        .with_context(|| format!("reading {}", args.qsplat.display()))?;
    let reference = Reference::open(&args.reference)?;
    let offset = DVec3::from(ours.info().codec.quant.offset);
    let camera = camera_at(ours.info(), args.distance);
    let reference_image = reference.render(&camera, size);
    let startup = ours.startup_bytes()?;
    let mut points = Vec::new();
    for s in numbers(&args.scales)? {
        let refine_px = size.map(|v| ((v as f32 * s).round() as u32).clamp(1, 16_384));
        let (mut stream, first) = ours.open_stream()?;
        let view = stream.view(camera, refine_px)?;
        let image = render_ours(stream.session(), &camera, size, &reference.settings()).image;
        let fidelity = compare(&image, &reference_image).context("image sizes")?;
        points.push(CurvePoint {
            system: "ours",
            threshold_px: 2.0 / s,
            bytes: startup + first.packed + view.packed,
            fidelity,
        });
    }
    let view = ViewGeometry::new(&shifted(&camera, offset, DVec3::ZERO), size);
    for t in numbers(&args.qsplat_px)? {
        let mut drawn = Vec::new();
        let update = QsStream::new(&qsplat).update_with(&view, t, |s| {
            drawn.push((s.node, s.diameter_px));
        });
        let image = render_qsplat(&qsplat, &drawn, offset, &camera, size).image;
        let fidelity = compare(&image, &reference_image).context("image sizes")?;
        points.push(CurvePoint {
            system: "QSplat",
            threshold_px: t,
            bytes: update.new_bytes,
            fidelity,
        });
    }
    Ok(points)
}

pub fn write_csv(points: &[CurvePoint], out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(out, "system,threshold_px,bytes,psnr_db,ssim,iou,holes")?;
    for p in points {
        writeln!(
            out,
            "{},{},{},{:.3},{:.4},{:.4},{:.5}",
            p.system,
            p.threshold_px,
            p.bytes,
            p.fidelity.psnr_db,
            p.fidelity.ssim,
            p.fidelity.silhouette_iou,
            p.fidelity.hole_fraction
        )?;
    }
    Ok(())
}

/// Ours' PSNR minus QSplat's at each of QSplat's byte counts, ours interpolated in log bytes
/// (`None` where QSplat's bytes lie outside our traced range).
pub fn psnr_gain_at_equal_bytes(points: &[CurvePoint]) -> Vec<(u64, Option<f64>)> {
    let mut ours: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.system == "ours")
        .map(|p| ((p.bytes as f64).ln(), p.fidelity.psnr_db))
        .collect();
    ours.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
        .iter()
        .filter(|p| p.system == "QSplat")
        .map(|q| {
            let x = (q.bytes as f64).ln();
            let gain = ours.windows(2).find_map(|w| {
                let (a, b) = (w[0], w[1]);
                (a.0 <= x && x <= b.0 && b.0 > a.0).then(|| {
                    let t = (x - a.0) / (b.0 - a.0);
                    a.1 + t * (b.1 - a.1) - q.fidelity.psnr_db
                })
            });
            (q.bytes, gain)
        })
        .collect()
}
