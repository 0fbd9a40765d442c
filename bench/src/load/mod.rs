//! `cas-bench load`: many probe sessions at once from one process (one tokio task each), all
//! flying the same camera path, each starting at a different frame, at a fixed View rate.
//! Every session is opened and fully refined first; the clock starts when all are ready.
//! Reports update latency percentiles, bytes per second and, given the server's pid, the CPU
//! the server used (from `/proc`), and, given its `/metrics` URL, the server's own latency
//! (View taken → Update written) over the same updates. It also says whether the slow updates
//! came in shared stalls (every session late at once: a paused process or CPU) or alone
//! (`stalls`). Loopback only and bounded in clients and time: it is a measurement tool, not a
//! traffic generator.

mod pause_meter;
mod scrape;
mod stalls;

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use cas_client::connection::Endpoint;
use clap::Args;
use procfs::process::Process;
use serde::Serialize;
use tokio::sync::{Barrier, watch};

use cas_client::camera_path::ModelFrame;
use cas_client::remote::RemoteSession;
use pause_meter::{PauseMeter, PauseReport};
use scrape::Histogram;
use stalls::{Sample, StallReport};

use cas_client::cli::StreamArgs;

pub const MAX_CLIENTS: usize = 1000;
pub const MAX_SECONDS: f64 = 600.0;

/// Load a local server with concurrent probe sessions and report latency and CPU.
#[derive(Args, Debug, Clone)]
pub struct LoadArgs {
    #[command(flatten)]
    pub stream: StreamArgs,
    #[command(flatten)]
    pub access: cas_client::cli::AccessArgs,
    /// Concurrent sessions (at most 1000).
    #[arg(long, default_value_t = 200)]
    pub clients: usize,
    /// How long to run, seconds (at most 600).
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Process id of the server, to report its CPU time and memory.
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// The server's metrics page (http://127.0.0.1:PORT/metrics), to report its own latency.
    #[arg(long, value_name = "URL")]
    pub metrics: Option<String>,
    /// Write every timed update as CSV (client, sent_s, update_ms) to this file.
    #[arg(long, value_name = "FILE")]
    pub latencies: Option<PathBuf>,
    /// Run a pause meter through the timed phase (a thread waking every millisecond) and
    /// report how late it woke: the machine's own stalls.
    #[arg(long)]
    pub pause_meter: bool,
}

#[derive(Default)]
struct ClientResult {
    first_update_ms: f64,
    samples: Vec<Sample>,
    bytes_in: u64,
    not_converged: u64,
}

#[derive(Serialize)]
struct LoadReport {
    clients: usize,
    /// Opening every session and its first, full refinement (not in the figures below).
    warm_up_seconds: f64,
    p50_first_update_ms: f64,
    seconds: f64,
    fps_per_client: f64,
    updates: usize,
    updates_per_sec: f64,
    p50_update_ms: f64,
    p99_update_ms: f64,
    max_update_ms: f64,
    bytes_in_per_sec: f64,
    updates_not_converged: u64,
    failed_clients: usize,
    server_cpu_cores: Option<f64>,
    server_rss_mib: Option<f64>,
    load_tool_cpu_cores: Option<f64>,
    /// From the server's histogram over the timed phase (bucket bounds, so upper bounds). All
    /// absent without `--metrics`; a percentile alone is absent when it lies past the last
    /// finite bucket (2.5 s).
    server_updates: Option<u64>,
    server_p50_update_ms_at_most: Option<f64>,
    server_p99_update_ms_at_most: Option<f64>,
    #[serde(flatten)]
    stalls: StallReport,
    #[serde(flatten)]
    pauses: Option<PauseReport>,
}

/// The hosts `load` talks to: this machine only.
pub(crate) fn is_loopback_host(host: &str) -> bool {
    matches!(host, "127.0.0.1" | "localhost" | "[::1]")
}

fn ensure_loopback(url: &str) -> anyhow::Result<()> {
    let endpoint = Endpoint::parse(url)?;
    let host = endpoint.authority().rsplit_once(':').map_or("", |(h, _)| h);
    if !is_loopback_host(host) {
        bail!("load runs against a loopback server only (got host {host:?})");
    }
    Ok(())
}

/// utime + stime of a process (`"self"` or a pid), seconds.
fn cpu_seconds(pid: &str) -> Option<f64> {
    let process = match pid {
        "self" => Process::myself(),
        pid => Process::new(pid.parse().ok()?),
    }
    .ok()?;
    let stat = process.stat().ok()?;
    Some((stat.utime + stat.stime) as f64 / procfs::ticks_per_second() as f64)
}

fn rss_mib(pid: u32) -> Option<f64> {
    let process = Process::new(i32::try_from(pid).ok()?).ok()?;
    let kib = process.status().ok()?.vmrss?;
    Some(kib as f64 / 1024.0)
}

fn model_frame(stream: &RemoteSession) -> anyhow::Result<&ModelFrame> {
    stream.frame().context("the session has no model open")
}

/// Opens a session and flies its first frame (the full refinement from the initial cut), so
/// the timed phase measures steady-state updates only.
async fn warm_up(args: &StreamArgs, index: usize) -> anyhow::Result<(RemoteSession, u32, f64)> {
    let mut stream = RemoteSession::open(&args.server, &args.model, "cas-bench load").await?;
    // Spread the sessions over the path, as real users would be.
    let frame = (index as u32).wrapping_mul(7) % args.path.frames;
    let camera = args.path.camera(frame, model_frame(&stream)?);
    let first = stream
        .step(camera, args.size, args.mode, args.budget)
        .await?;
    Ok((stream, (frame + 1) % args.path.frames, first.update_ms))
}

async fn one_client(
    args: StreamArgs,
    index: usize,
    ready: Arc<Barrier>,
    mut go: watch::Receiver<Option<(Instant, Instant)>>,
) -> anyhow::Result<ClientResult> {
    let warmed = warm_up(&args, index).await;
    // Every task reaches the barrier, failed or not, so the others are not held forever.
    ready.wait().await;
    let (mut stream, mut frame, first_ms) = warmed?;
    let (started, deadline) = match *go.wait_for(Option::is_some).await? {
        Some(times) => times,
        None => bail!("no start signal"),
    };
    let mut result = ClientResult {
        first_update_ms: first_ms,
        ..ClientResult::default()
    };
    let pace = Duration::from_secs_f64(1.0 / args.fps.max(0.1));
    // Spread the sends over one frame interval.
    let mut next_at = Instant::now() + pace.mul_f64((index % 97) as f64 / 97.0);
    let start_bytes = stream.bytes_in();
    // A session whose updates come slower than its pace sends the next View at once, and
    // every session stops at the deadline: an overloaded server serves fewer updates than
    // asked instead of stretching the run.
    while next_at < deadline && Instant::now() < deadline {
        tokio::time::sleep_until(next_at.into()).await;
        next_at += pace;
        let camera = args.path.camera(frame, model_frame(&stream)?);
        let sent_s = started.elapsed().as_secs_f64();
        let stats = stream
            .step(camera, args.size, args.mode, args.budget)
            .await?;
        result.samples.push(Sample {
            sent_s,
            update_ms: stats.update_ms,
        });
        result.not_converged += u64::from(!stats.converged);
        frame = (frame + 1) % args.path.frames;
    }
    result.bytes_in = stream.bytes_in() - start_bytes;
    stream.close().await;
    Ok(result)
}

/// A percentile bound of the server's histogram in milliseconds; JSON has no infinity, so a
/// percentile past the last finite bucket is reported as absent.
fn server_ms(histogram: Option<&Histogram>, p: f64) -> Option<f64> {
    histogram?
        .percentile_at_most(p)
        .filter(|s| s.is_finite())
        .map(|s| s * 1e3)
}

fn write_latencies(path: &std::path::Path, samples: &[(usize, Sample)]) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(out, "client,sent_s,update_ms")?;
    for (client, s) in samples {
        writeln!(out, "{client},{:.6},{:.3}", s.sent_s, s.update_ms)?;
    }
    out.flush()
}

pub(crate) fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[rank.min(sorted.len() - 1)]
}

pub async fn run(args: LoadArgs) -> anyhow::Result<()> {
    ensure_loopback(&args.stream.server)?;
    args.access.apply()?;
    if let Some(url) = &args.metrics {
        scrape::check_url(url)?;
    }
    if args.clients == 0 || args.clients > MAX_CLIENTS {
        bail!("--clients must be 1..={MAX_CLIENTS}");
    }
    if !(args.seconds > 0.0 && args.seconds <= MAX_SECONDS) {
        bail!("--seconds must be in (0, {MAX_SECONDS}]");
    }
    let pid = args.server_pid.map(|p| p.to_string());
    let warm_start = Instant::now();
    let ready = Arc::new(Barrier::new(args.clients + 1));
    let (go_tx, go_rx) = watch::channel(None);
    let tasks: Vec<_> = (0..args.clients)
        .map(|i| {
            tokio::spawn(one_client(
                args.stream.clone(),
                i,
                Arc::clone(&ready),
                go_rx.clone(),
            ))
        })
        .collect();
    ready.wait().await;
    let warm_up_seconds = warm_start.elapsed().as_secs_f64();
    // After every session's warm-up, so the server's figures cover the timed updates only.
    let metrics_before = match &args.metrics {
        Some(url) => Some(scrape::fetch(url).await?),
        None => None,
    };
    let server_cpu_before = pid.as_deref().and_then(cpu_seconds);
    let self_cpu_before = cpu_seconds("self");
    let meter = match args.pause_meter {
        true => Some(PauseMeter::start().context("starting the pause meter")?),
        false => None,
    };
    let started = Instant::now();
    go_tx.send(Some((
        started,
        started + Duration::from_secs_f64(args.seconds),
    )))?;
    let mut samples: Vec<(usize, Sample)> = Vec::new();
    let mut first = Vec::new();
    let mut bytes_in = 0u64;
    let mut not_converged = 0u64;
    let mut failed = 0usize;
    for (client, task) in tasks.into_iter().enumerate() {
        match task.await.context("client task")? {
            Ok(r) => {
                samples.extend(r.samples.into_iter().map(|s| (client, s)));
                first.push(r.first_update_ms);
                bytes_in += r.bytes_in;
                not_converged += r.not_converged;
            }
            Err(e) => {
                failed += 1;
                eprintln!("client failed: {e:#}");
            }
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let pauses = meter.map(PauseMeter::finish);
    let server_cpu_after = pid.as_deref().and_then(cpu_seconds);
    let self_cpu_after = cpu_seconds("self");
    let server_histogram = match (&args.metrics, &metrics_before) {
        (Some(url), Some(before)) => Some(scrape::fetch(url).await?.since(before)?),
        _ => None,
    };
    if let Some(path) = &args.latencies {
        write_latencies(path, &samples).with_context(|| format!("writing {}", path.display()))?;
    }
    let stall_samples: Vec<Sample> = samples.iter().map(|&(_, s)| s).collect();
    let stalls = stalls::analyse(&stall_samples, 1.0 / args.stream.fps.max(0.1));
    let mut latencies: Vec<f64> = stall_samples.iter().map(|s| s.update_ms).collect();
    latencies.sort_by(f64::total_cmp);
    first.sort_by(f64::total_cmp);
    let cores = |before: Option<f64>, after: Option<f64>| Some((after? - before?) / elapsed);
    let report = LoadReport {
        clients: args.clients,
        warm_up_seconds,
        p50_first_update_ms: percentile(&first, 50.0),
        seconds: elapsed,
        fps_per_client: args.stream.fps,
        updates: latencies.len(),
        updates_per_sec: latencies.len() as f64 / elapsed,
        p50_update_ms: percentile(&latencies, 50.0),
        p99_update_ms: percentile(&latencies, 99.0),
        max_update_ms: latencies.last().copied().unwrap_or(0.0),
        bytes_in_per_sec: bytes_in as f64 / elapsed,
        updates_not_converged: not_converged,
        failed_clients: failed,
        server_cpu_cores: cores(server_cpu_before, server_cpu_after),
        server_rss_mib: args.server_pid.and_then(rss_mib),
        load_tool_cpu_cores: cores(self_cpu_before, self_cpu_after),
        server_updates: server_histogram.as_ref().map(Histogram::count),
        server_p50_update_ms_at_most: server_ms(server_histogram.as_ref(), 50.0),
        server_p99_update_ms_at_most: server_ms(server_histogram.as_ref(), 99.0),
        stalls,
        pauses,
    };
    println!("{}", serde_json::to_string(&report)?);
    if failed > 0 {
        bail!("{failed} of {} clients failed", args.clients);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_remote_servers_and_reads_percentiles() {
        assert!(ensure_loopback("tcp://127.0.0.1:7878").is_ok());
        assert!(ensure_loopback("ws://localhost:8080/ws").is_ok());
        assert!(ensure_loopback("tcp://10.0.0.1:7878").is_err());
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!((percentile(&v, 50.0), percentile(&v, 100.0)), (3.0, 5.0));
        assert!(cpu_seconds("self").is_some_and(|s| s >= 0.0));
    }
}
