//! Peer codecs on our inputs: `cas-bench export-points` writes an input as the importer sees
//! it (a binary PLY in the input's local frame, where f32 keeps full precision, with colour
//! when it has some) for a peer encoder to compress (Draco, `scripts/draco_rd.py`);
//! `cas-bench points` measures the peer's decoded points against the input by the measures
//! `cas-server eval` gives our archives (`cas_server::eval::points`).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use cas_server::eval::points::{PointSetReport, evaluate_point_set};
use cas_server::eval::positions_relative_to;
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use clap::Args;

#[derive(Args, Debug)]
pub struct PointsArgs {
    /// The decoded points, in the local frame `export-points` wrote (any format the importer
    /// reads; only positions are used).
    #[arg(long)]
    pub points: PathBuf,
    /// The original input files (normals are computed as for an archive build).
    #[arg(long, required = true, num_args = 1..)]
    pub against: Vec<PathBuf>,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The input files, as for `cas-server build`.
    #[arg(required = true, num_args = 1..)]
    pub input: Vec<PathBuf>,
    /// The PLY to write.
    #[arg(long)]
    pub out: PathBuf,
}

fn read_input(paths: &[PathBuf]) -> anyhow::Result<PointCloud> {
    import_paths(paths, &ImportOptions::default()).context("reading the input")
}

pub fn run_points(args: &PointsArgs) -> anyhow::Result<PointSetReport> {
    let input = read_input(&args.against)?;
    let decoded = import_paths(
        std::slice::from_ref(&args.points),
        &ImportOptions {
            compute_normals: false,
            ..ImportOptions::default()
        },
    )
    .with_context(|| format!("reading {}", args.points.display()))?;
    // The decoded file's coordinates are the input's local frame: its origin is 0 there.
    let points = positions_relative_to(&decoded, [0.0; 3]);
    Ok(evaluate_point_set(&input, &points)?)
}

/// Writes the input's points; returns how many.
pub fn run_export(args: &ExportArgs) -> anyhow::Result<usize> {
    let cloud = read_input(&args.input)?;
    write_ply(&args.out, &cloud).with_context(|| format!("writing {}", args.out.display()))?;
    Ok(cloud.positions.len())
}

fn write_ply(path: &Path, cloud: &PointCloud) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(out, "ply\nformat binary_little_endian 1.0")?;
    writeln!(out, "element vertex {}", cloud.positions.len())?;
    writeln!(out, "property float x\nproperty float y\nproperty float z")?;
    if cloud.colors.is_some() {
        writeln!(
            out,
            "property uchar red\nproperty uchar green\nproperty uchar blue"
        )?;
    }
    writeln!(out, "end_header")?;
    for (i, p) in cloud.positions.iter().enumerate() {
        for v in p {
            out.write_all(&v.to_le_bytes())?;
        }
        if let Some(c) = cloud.colors.as_ref().and_then(|c| c.get(i)) {
            out.write_all(c)?;
        }
    }
    out.flush()
}
