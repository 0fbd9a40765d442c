//! Imports the given files (one merged cloud, normals completed) and prints the wall time per
//! phase, the point count, where normals came from and the peak resident memory (VmHWM).
//!
//! `cargo run --release -p cas-server --example import_bench -- ../shared/data/lidar/autzen-full.laz`

use std::path::PathBuf;
use std::time::Instant;

use cas_server::import::{ImportOptions, import_paths_with_report};

/// Peak resident set size in bytes, from /proc/self/status (Linux only).
fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// User + system CPU seconds of this process so far, from /proc/self/stat (100 ticks/s).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn main() -> anyhow::Result<()> {
    let paths: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    anyhow::ensure!(!paths.is_empty(), "usage: import_bench FILE...");
    let threads = rayon::current_num_threads();
    let start = Instant::now();
    let read_cpu_start = cpu_seconds();
    let read_only = ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    };
    let (cloud, _) = import_paths_with_report(&paths, &read_only)?;
    let read_s = start.elapsed().as_secs_f64();
    let read_cpu = cpu_seconds() - read_cpu_start;
    let read_peak = peak_rss_bytes().unwrap_or(0);
    drop(cloud);
    let start = Instant::now();
    let cpu_start = cpu_seconds();
    let (cloud, report) = import_paths_with_report(&paths, &ImportOptions::default())?;
    let total_s = start.elapsed().as_secs_f64();
    let points = cloud.positions.len();
    let peak = peak_rss_bytes().unwrap_or(0);
    println!(
        "input: {}",
        paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!("threads: {threads}");
    println!(
        "points: {points}  faces: {}  colour: {}",
        cloud.faces.as_ref().map_or(0, Vec::len),
        cloud.colors.is_some()
    );
    println!(
        "read only (no normals): {read_s:.2} s wall, {read_cpu:.2} s CPU, peak RSS {:.0} MB",
        read_peak as f64 / 1e6
    );
    println!(
        "read + normals: {total_s:.2} s wall, {:.2} s CPU",
        cpu_seconds() - cpu_start
    );
    println!(
        "peak RSS: {:.0} MB = {:.1} bytes/point",
        peak as f64 / 1e6,
        peak as f64 / points.max(1) as f64
    );
    println!("report: {report:?}");
    Ok(())
}
