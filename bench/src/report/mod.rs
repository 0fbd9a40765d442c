//! `cas-bench report`: the bandwidth report (issue "fidelity per byte"), so far its distance
//! sweep. For each model it builds our archive from the real input (if not built yet), runs
//! the sweep of `crate::sweep` against the model's real peer file (QSplat for the meshes,
//! COPC for the COPC scans) at each window size, and writes `DIR/MODEL-WxH.csv`,
//! `DIR/MODEL-WxH.png` and `DIR/report.md` with the tables, the plots and how each figure
//! was made. `--quick` runs one small model at three distances in one small window (CI).

mod markdown;
mod plot;

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::sweep::{DEFAULT_DISTANCES, SweepArgs, SweepRow, Systems, run_sweep, write_csv};

/// Models the report knows: name, input under the data folder, the real peer file.
const MODELS: &[(&str, &str, Peer)] = &[
    (
        "bunny",
        "meshes/bunny.obj",
        Peer::Qsplat("peers/qsplat/bunny.qs"),
    ),
    (
        "armadillo",
        "meshes/armadillo.obj",
        Peer::Qsplat("peers/qsplat/armadillo.qs"),
    ),
    (
        "venus",
        "meshes/venus.off",
        Peer::Qsplat("peers/qsplat/venus.qs"),
    ),
    (
        "horse",
        "meshes/horse.ply",
        Peer::Qsplat("peers/qsplat/horse.qs"),
    ),
    (
        "laurana",
        "meshes/laurana.ply",
        Peer::Qsplat("peers/qsplat/laurana.qs"),
    ),
    (
        "lion-takanawa",
        "lidar/lion-takanawa.copc.laz",
        Peer::Copc("lidar/lion-takanawa.copc.laz"),
    ),
    (
        "lone-star",
        "lidar/lone-star.copc.laz",
        Peer::Copc("lidar/lone-star.copc.laz"),
    ),
];

#[derive(Clone, Copy, Debug)]
enum Peer {
    Qsplat(&'static str),
    Copc(&'static str),
}

impl Peer {
    fn name(self) -> &'static str {
        match self {
            Peer::Qsplat(_) => "QSplat",
            Peer::Copc(_) => "COPC",
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct ReportArgs {
    /// Models to measure (default: bunny, armadillo, venus, lion-takanawa, lone-star).
    #[arg(long, value_delimiter = ',')]
    pub models: Vec<String>,
    /// One small model, three distances, one 512×512 window: a smoke run for CI.
    #[arg(long)]
    pub quick: bool,
    /// The real data folder (inputs and peer files).
    #[arg(long, default_value = "../shared/data")]
    pub data: PathBuf,
    /// Output folder: CSV, PNG plots, report.md (and the archives it builds, in archives/).
    #[arg(long)]
    pub out: PathBuf,
}

/// Bytes against PSNR for one model at one distance.
pub struct CurveRun {
    pub model: String,
    pub peer: &'static str,
    pub distance: f32,
    pub size: String,
    pub points: Vec<crate::curve::CurvePoint>,
    pub csv: String,
    pub png: String,
}

/// One model along one camera path.
pub struct PathRun {
    pub model: String,
    pub peer: &'static str,
    pub spec: String,
    pub size: String,
    pub rows: Vec<crate::path::PathRow>,
    pub csv: String,
    pub png: String,
}

/// One model at one window.
pub struct ModelRun {
    pub model: String,
    pub peer: &'static str,
    pub size: String,
    pub rows: Vec<SweepRow>,
    pub csv: String,
    pub png: String,
}

/// Everything the report says about how it was made.
pub struct RunInfo {
    pub command: String,
    pub distances: String,
    pub machine: String,
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cores} cores, {cpu}")
}

pub fn run_report(args: &ReportArgs) -> anyhow::Result<PathBuf> {
    let (curve_distances, curve_scales, curve_qsplat_px, curve_copc_px): (
        Vec<f32>,
        &str,
        &str,
        &str,
    ) = if args.quick {
        (vec![24.0], "0.25,0.5,1", "16,8,4", "8,2")
    } else {
        (
            vec![4.0, 12.0, 24.0],
            crate::curve::DEFAULT_SCALES,
            crate::curve::DEFAULT_QSPLAT_PX,
            crate::curve::DEFAULT_COPC_PX,
        )
    };
    let (names, distances, sizes): (Vec<String>, &str, Vec<&str>) = if args.quick {
        (vec!["bunny".into()], "2,12,48", vec!["512x512"])
    } else if args.models.is_empty() {
        (
            ["bunny", "armadillo", "venus", "lion-takanawa", "lone-star"]
                .map(String::from)
                .to_vec(),
            DEFAULT_DISTANCES,
            vec!["1024x1024", "1920x1080"],
        )
    } else {
        (
            args.models.clone(),
            DEFAULT_DISTANCES,
            vec!["1024x1024", "1920x1080"],
        )
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let paths: &[&str] = if args.quick {
        &["orbit:4,8"]
    } else {
        &["orbit:4,48", "approach:24,1.5,40", "fly:1.2,48"]
    };
    let mut runs = Vec::new();
    let mut curves = Vec::new();
    let mut path_runs = Vec::new();
    for name in &names {
        let Some(&(_, input, peer)) = MODELS.iter().find(|m| m.0 == name) else {
            let known: Vec<&str> = MODELS.iter().map(|m| m.0).collect();
            anyhow::bail!("unknown model {name:?}; known: {}", known.join(", "));
        };
        let input = args.data.join(input);
        anyhow::ensure!(input.exists(), "{} not found (see --data)", input.display());
        let ours = crate::ours::archive(&args.out.join("archives"), name, &input)?;
        let (qsplat, copc) = match peer {
            Peer::Qsplat(p) => (Some(args.data.join(p)), None),
            Peer::Copc(p) => (None, Some(args.data.join(p))),
        };
        for size in &sizes {
            let sweep = SweepArgs {
                systems: Systems::new(ours.clone(), qsplat.clone(), copc.clone(), size),
                distances: distances.into(),
                // Meshes are drawn as triangles, scans as discs (`fidelity::cloud`).
                reference: Some(input.clone()),
                images: None,
                csv: None,
            };
            let rows = run_sweep(&sweep).with_context(|| format!("sweep of {name} at {size}"))?;
            let stem = format!("{name}-{size}");
            let csv = format!("{stem}.csv");
            let mut file = std::io::BufWriter::new(
                std::fs::File::create(args.out.join(&csv)).context("creating the CSV")?,
            );
            write_csv(&rows, &mut file)?;
            let png = format!("{stem}.png");
            let title = format!("{name}, {size}: bytes to converge");
            plot::bytes_plot(&args.out.join(&png), &title, &rows, peer.name())?;
            runs.push(ModelRun {
                model: name.clone(),
                peer: peer.name(),
                size: (*size).into(),
                rows,
                csv,
                png,
            });
        }
        for spec in paths {
            let size = sizes[0];
            let args_path = crate::path::PathArgs {
                systems: Systems::new(ours.clone(), qsplat.clone(), copc.clone(), size),
                path: (*spec).into(),
                csv: None,
            };
            let rows = crate::path::run_path(&args_path)
                .with_context(|| format!("path {spec} of {name}"))?;
            let kind = spec.split(':').next().unwrap_or("path");
            let stem = format!("{name}-path-{kind}-{size}");
            let (csv, png) = (format!("{stem}.csv"), format!("{stem}.png"));
            let mut file = std::io::BufWriter::new(
                std::fs::File::create(args.out.join(&csv)).context("creating the CSV")?,
            );
            crate::path::write_csv(&rows, &mut file)?;
            let kb = |b: u64| b as f64 / 1000.0;
            let ours_kb: Vec<f64> = rows.iter().map(|r| kb(r.ours_bytes)).collect();
            let peer_kb: Vec<f64> = rows
                .iter()
                .filter_map(|r| r.qsplat_bytes.or(r.copc_bytes).map(kb))
                .collect();
            plot::path_plot(
                &args.out.join(&png),
                &format!("{name}, {spec}, {size}: bytes along the path"),
                &[
                    ("ours (statistical points, packed)", ours_kb),
                    (peer.name(), peer_kb),
                ],
            )?;
            path_runs.push(PathRun {
                model: name.clone(),
                peer: peer.name(),
                spec: (*spec).into(),
                size: size.into(),
                rows,
                csv,
                png,
            });
        }
        let size = sizes[0];
        let mut curve = crate::curve::CurveArgs {
            ours: ours.clone(),
            qsplat: qsplat.clone(),
            copc: copc.clone(),
            reference: input.clone(),
            distance: 0.0,
            size: size.into(),
            scales: curve_scales.into(),
            qsplat_px: curve_qsplat_px.into(),
            copc_px: curve_copc_px.into(),
            csv: None,
        };
        let curve_inputs = crate::curve::CurveInputs::open(&curve)
            .with_context(|| format!("opening the curve inputs of {name}"))?;
        for &distance in &curve_distances {
            curve.distance = distance;
            let points = crate::curve::trace_curve(&curve, &curve_inputs)
                .with_context(|| format!("curve of {name} at d = {distance}"))?;
            let stem = format!("{name}-curve-d{distance}-{size}");
            let (csv, png) = (format!("{stem}.csv"), format!("{stem}.png"));
            let mut file = std::io::BufWriter::new(
                std::fs::File::create(args.out.join(&csv)).context("creating the CSV")?,
            );
            crate::curve::write_csv(&points, &mut file)?;
            let line = |system: &str| -> Vec<(f64, f64)> {
                points
                    .iter()
                    .filter(|p| p.system == system)
                    .map(|p| (p.bytes as f64 / 1000.0, p.fidelity.psnr_db))
                    .collect()
            };
            plot::psnr_plot(
                &args.out.join(&png),
                &format!("{name}, {distance} radii, {size}: PSNR against bytes"),
                &[
                    ("ours (statistical points)", line("ours")),
                    (peer.name(), line(peer.name())),
                ],
            )?;
            curves.push(CurveRun {
                model: name.clone(),
                peer: peer.name(),
                distance,
                size: size.into(),
                points,
                csv,
                png,
            });
        }
    }
    let info = RunInfo {
        command: if args.quick {
            "cas-bench report --quick".into()
        } else {
            format!("cas-bench report --models {}", names.join(","))
        },
        distances: distances.into(),
        machine: machine(),
    };
    let report = args.out.join("report.md");
    std::fs::write(&report, markdown::report(&runs, &curves, &path_runs, &info))
        .with_context(|| format!("writing {}", report.display()))?;
    Ok(report)
}
