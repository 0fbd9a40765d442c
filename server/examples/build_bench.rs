//! Imports the given input files, builds the statistical point tree and its codebooks, and
//! prints the wall time of each phase and the peak resident memory (VmHWM), e.g.
//! `cargo run --release -p cas-server --example build_bench -- ../shared/data/lidar/autzen-full.laz`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use cas_server::import::{ImportOptions, import_paths};
use cas_server::sp::{BuildParams, BuildPhase, build_codebooks, build_tree, quant_params};

fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// User + system CPU seconds of this process so far (fields 14 and 15 of /proc/self/stat,
/// in clock ticks of 1/100 s). Next to wall time it shows how much of the machine a phase got.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn report(phase: &str, start: Instant) {
    let hwm = peak_rss_mib().map_or_else(|| "?".to_string(), |m| format!("{m:.0}"));
    let cpu = cpu_seconds().map_or_else(|| "?".to_string(), |c| format!("{c:.1}"));
    println!(
        "{phase:<12} {:>8.2} s   process CPU so far {cpu} s   peak RSS so far {hwm} MiB",
        start.elapsed().as_secs_f64()
    );
}

fn main() -> anyhow::Result<()> {
    let paths: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if paths.is_empty() {
        bail!("usage: build_bench INPUT...");
    }
    println!("{} threads", rayon::current_num_threads());
    let total = Instant::now();

    let start = Instant::now();
    let cloud = import_paths(&paths, &ImportOptions::default()).context("import")?;
    report("import", start);
    let n = cloud.positions.len();
    println!("{n} points, colour: {}", cloud.colors.is_some());

    let params = BuildParams::default();
    let phase_start = std::sync::Mutex::new(Instant::now());
    let start = Instant::now();
    let tree = build_tree(&cloud, &params, &|p| {
        if p.done == p.total
            && let Ok(mut t) = phase_start.lock()
        {
            let name = match p.phase {
                BuildPhase::Split => "  split",
                BuildPhase::Statistics => "  stats",
            };
            report(name, *t);
            *t = Instant::now();
        }
    })?;
    report("build", start);
    let depth = tree.depths().into_iter().max().unwrap_or(0);
    let leaves = (0..tree.len()).filter(|&i| tree.is_leaf(i)).count();
    println!("{} nodes, {leaves} leaves, depth {depth}", tree.len());

    let start = Instant::now();
    let books = build_codebooks(&tree.nodes, params.codebook_sizes);
    report("codebooks", start);
    println!(
        "codebooks: {} σ_p, {} σ_n, {} σ_c",
        books.sigma_p.len(),
        books.sigma_n.len(),
        books.sigma_c.len()
    );
    let quant = quant_params(&cloud, &tree);
    println!("local bbox {:?} .. {:?}", quant.bbox_min, quant.bbox_max);

    report("total", total);
    if let Some(mib) = peak_rss_mib() {
        println!(
            "peak RSS {mib:.0} MiB = {:.1} bytes per input point",
            mib * 1048576.0 / n.max(1) as f64
        );
    }
    Ok(())
}
