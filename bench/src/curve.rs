//! `cas-bench curve`: bytes against image fidelity at one eye distance, each system traced
//! over its own refinement threshold — the comparison at equal bytes (thesis Fig 6.5, issue
//! "fidelity per byte", item 4).
//!
//! * **ours**: the split threshold of §5.2.3 is fixed at α¹ > 2 px, and α¹ scales with the
//!   focal length in pixels, so refining for a viewport `s` times the window's size is exactly
//!   refining the window at 2/s px; the converged cut is then drawn in the real window.
//! * **QSplat**: its projected-diameter threshold is a parameter of the traversal.
//! * **COPC**: the Potree-style viewer's spacing threshold (a node is fetched while its
//!   parent's spacing projects above it), under Potree's 1 M point budget.
//!
//! Each point converges from scratch (startup included) and is drawn and compared with the
//! input's reference image as in `crate::fidelity` (a mesh's triangles, a scan's discs).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use glam::DVec3;
use serde::Serialize;

use crate::copc::{CopcFile, CopcStream, POTREE_POINT_BUDGET};
use crate::fidelity::{Fidelity, Reference, compare, render_copc, render_ours, render_qsplat};
use crate::ours::OursModel;
use crate::qsplat::{QsModel, QsStream};
use crate::sweep::{camera_at, parse_size, shifted};
use cas_protocol::view::ViewGeometry;

/// Viewport scales for ours: equivalent thresholds of 40 px down to 1 px (near views are
/// leaf-limited: their leaves stay above 2 px until the threshold is tens of pixels).
pub const DEFAULT_SCALES: &str = "0.05,0.07,0.1,0.14,0.2,0.28,0.4,0.56,0.8,1,1.4,2";
/// QSplat diameter thresholds, in pixels.
pub const DEFAULT_QSPLAT_PX: &str = "64,32,16,11,8,5.6,4,2.8,2,1.4,1";
/// COPC spacing thresholds, in pixels (Potree's default is 2).
pub const DEFAULT_COPC_PX: &str = "64,32,16,8,4,2,1,0.5";

#[derive(Args, Debug, Clone)]
#[command(group(clap::ArgGroup::new("peer").required(true).args(["qsplat", "copc"])))]
pub struct CurveArgs {
    #[arg(long, value_name = "FILE")]
    pub ours: PathBuf,
    /// The peer: a QSplat file of the same mesh...
    #[arg(long, value_name = "FILE")]
    pub qsplat: Option<PathBuf>,
    /// ...or a COPC file of the same scan.
    #[arg(long, value_name = "FILE")]
    pub copc: Option<PathBuf>,
    /// The input mesh or scan (the reference image).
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
    /// COPC thresholds (projected parent spacing, px).
    #[arg(long, default_value = DEFAULT_COPC_PX)]
    pub copc_px: String,
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// One operating point.
#[derive(Clone, Debug, Serialize)]
pub struct CurvePoint {
    /// "ours", "QSplat" or "COPC".
    pub system: &'static str,
    /// Ours: the equivalent split threshold α¹ in px (2/s); QSplat: its diameter threshold;
    /// COPC: its spacing threshold.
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

/// The files a curve reads, opened once so that several distances can share them (a scan's
/// reference builds its discs from a nearest-neighbour search of every point).
pub struct CurveInputs {
    pub ours: OursModel,
    pub reference: Reference,
    pub qsplat: Option<QsModel>,
    pub copc: Option<CopcFile>,
}

impl CurveInputs {
    pub fn open(args: &CurveArgs) -> anyhow::Result<Self> {
        let qsplat = match &args.qsplat {
            Some(p) => Some(QsModel::open(p).with_context(|| format!("reading {}", p.display()))?),
            None => None,
        };
        let copc = match &args.copc {
            Some(p) => Some(CopcFile::open(p).with_context(|| format!("reading {}", p.display()))?),
            None => None,
        };
        Ok(Self {
            ours: OursModel::open(&args.ours)?,
            reference: Reference::open(&args.reference)?,
            qsplat,
            copc,
        })
    }
}

pub fn run_curve(args: &CurveArgs) -> anyhow::Result<Vec<CurvePoint>> {
    trace_curve(args, &CurveInputs::open(args)?)
}

/// The curve at `args.distance` over `args`' thresholds, from inputs already open (the file
/// paths in `args` are not read again).
pub fn trace_curve(args: &CurveArgs, inputs: &CurveInputs) -> anyhow::Result<Vec<CurvePoint>> {
    let size = parse_size(&args.size)?;
    let (ours, reference) = (&inputs.ours, &inputs.reference);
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
    if let Some(qsplat) = &inputs.qsplat {
        let view = ViewGeometry::new(&shifted(&camera, offset, DVec3::ZERO), size);
        for t in numbers(&args.qsplat_px)? {
            let mut drawn = Vec::new();
            let update = QsStream::new(qsplat).update_with(&view, t, |s| {
                drawn.push((s.node, s.diameter_px));
            });
            let image = render_qsplat(qsplat, &drawn, offset, &camera, size).image;
            let fidelity = compare(&image, &reference_image).context("image sizes")?;
            points.push(CurvePoint {
                system: "QSplat",
                threshold_px: t,
                bytes: update.new_bytes,
                fidelity,
            });
        }
    }
    if let Some(file) = &inputs.copc {
        let mut decoder = file.decoder()?;
        let view = ViewGeometry::new(&shifted(&camera, offset, file.local_offset()), size);
        for t in numbers(&args.copc_px)? {
            let mut stream = CopcStream::new(file);
            let update = stream.update(&view, t, POTREE_POINT_BUDGET);
            // Sorted, so that equal-depth squares overlap the same way every run.
            let mut keys: Vec<_> = stream.held_chunks().collect();
            keys.sort_unstable();
            let image = render_copc(file, &mut decoder, &keys, offset, &camera, size)?.image;
            let fidelity = compare(&image, &reference_image).context("image sizes")?;
            points.push(CurvePoint {
                system: "COPC",
                threshold_px: t,
                bytes: update.new_bytes,
                fidelity,
            });
        }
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

/// Our points sorted by bytes, as (ln bytes, PSNR).
fn ours_line(points: &[CurvePoint]) -> Vec<(f64, f64)> {
    let mut ours: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.system == "ours")
        .map(|p| ((p.bytes as f64).ln(), p.fidelity.psnr_db))
        .collect();
    ours.sort_by(|a, b| a.0.total_cmp(&b.0));
    ours
}

fn peer_points(points: &[CurvePoint]) -> impl Iterator<Item = &CurvePoint> {
    points.iter().filter(|p| p.system != "ours")
}

/// Ours' PSNR minus the peer's at each of the peer's byte counts, ours interpolated in log
/// bytes (`None` where the peer's bytes lie outside our traced range).
pub fn psnr_gain_at_equal_bytes(points: &[CurvePoint]) -> Vec<(u64, Option<f64>)> {
    let ours = ours_line(points);
    peer_points(points)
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

/// Our bytes for a peer operating point's PSNR, over the peer's bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BytesRatio {
    /// Ours first reaches the PSNR at this ratio (interpolated in log bytes).
    Exact(f64),
    /// Our cheapest point already beats the PSNR: the ratio is at most this.
    AtMost(f64),
    /// No traced point of ours reaches the PSNR.
    Unreached,
}

impl std::fmt::Display for BytesRatio {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BytesRatio::Exact(r) => write!(f, "{r:.2}"),
            BytesRatio::AtMost(r) => write!(f, "≤ {r:.2}"),
            BytesRatio::Unreached => f.write_str("not reached"),
        }
    }
}

/// At each peer operating point (in order): how many of our bytes buy the same PSNR, as a
/// fraction of the peer's (the "at equal image PSNR" comparison). Ours is walked in byte
/// order and the first crossing counts, since more bytes can cost PSNR where a finer cut
/// draws a thinner silhouette.
pub fn bytes_ratio_at_equal_psnr(points: &[CurvePoint]) -> Vec<(u64, BytesRatio)> {
    let ours = ours_line(points);
    peer_points(points)
        .map(|q| {
            let target = q.fidelity.psnr_db;
            let peer = q.bytes.max(1) as f64;
            let ratio = match ours.first() {
                None => BytesRatio::Unreached,
                Some(&(x, psnr)) if psnr >= target => BytesRatio::AtMost(x.exp() / peer),
                Some(_) => ours
                    .windows(2)
                    .find_map(|w| {
                        let (a, b) = (w[0], w[1]);
                        (a.1 < target && target <= b.1).then(|| {
                            let t = (target - a.1) / (b.1 - a.1);
                            BytesRatio::Exact((a.0 + t * (b.0 - a.0)).exp() / peer)
                        })
                    })
                    .unwrap_or(BytesRatio::Unreached),
            };
            (q.bytes, ratio)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(system: &'static str, bytes: u64, psnr_db: f64) -> CurvePoint {
        CurvePoint {
            system,
            threshold_px: 1.0,
            bytes,
            fidelity: Fidelity {
                psnr_db,
                ..Fidelity::default()
            },
        }
    }

    #[test]
    fn equal_psnr_ratio_interpolates_in_log_bytes_and_takes_the_first_crossing() {
        let points = [
            point("ours", 1_000, 20.0),
            point("ours", 4_000, 30.0),
            point("ours", 16_000, 28.0),
            point("ours", 64_000, 34.0),
            point("COPC", 8_000, 25.0),
            point("COPC", 100_000, 31.0),
            point("COPC", 50_000, 40.0),
            point("COPC", 10_000, 15.0),
        ];
        let ratios = bytes_ratio_at_equal_psnr(&points);
        // 25 dB is halfway (in PSNR) from 1 KB to 4 KB: 2 KB in log bytes, against 8 KB.
        let BytesRatio::Exact(r) = ratios[0].1 else {
            panic!("{:?}", ratios[0])
        };
        assert!((r - 0.25).abs() < 1e-9, "{r}");
        // 31 dB: not between 4 and 16 KB (30 -> 28), reached between 16 and 64 KB.
        let BytesRatio::Exact(r) = ratios[1].1 else {
            panic!("{:?}", ratios[1])
        };
        let expected = (16_000f64.ln() + 0.5 * (64_000f64.ln() - 16_000f64.ln())).exp() / 100_000.0;
        assert!((r - expected).abs() < 1e-9, "{r} against {expected}");
        assert_eq!(ratios[2].1, BytesRatio::Unreached);
        let BytesRatio::AtMost(r) = ratios[3].1 else {
            panic!("{:?}", ratios[3])
        };
        assert!((r - 0.1).abs() < 1e-9, "{r}");
    }

    #[test]
    fn equal_bytes_gain_is_measured_against_any_peer() {
        let points = [
            point("ours", 1_000, 20.0),
            point("ours", 4_000, 30.0),
            point("COPC", 2_000, 22.0),
            point("COPC", 8_000, 22.0),
        ];
        let gains = psnr_gain_at_equal_bytes(&points);
        assert_eq!(gains.len(), 2);
        assert!((gains[0].1.expect("inside") - 3.0).abs() < 1e-9);
        assert_eq!(gains[1], (8_000, None));
    }
}
