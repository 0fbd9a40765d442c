//! `cas-desktop probe`: a headless client that flies a camera path against a server, applies
//! every Update to its own cut and checks it against the server's digest (a mismatch is an
//! error and a non-zero exit), and prints one JSON line per frame plus a summary line — the
//! bytes-per-frame measurement of the thesis' bandwidth claim (Fig 6.5b). A lost link is
//! resumed with back-off; the summary counts resumes and any node payload sent again.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;

use clap::Args;
use serde::Serialize;

use cas_client::remote::{RemoteSession, Retry};

use cas_client::cli::StreamArgs;

/// Fly a camera path against a server and report bytes, cut size and latency per frame.
#[derive(Args, Debug, Clone)]
pub struct ProbeArgs {
    #[command(flatten)]
    pub stream: StreamArgs,
    /// Also write `frame,bytes_in,nodes_in_cut,points_to_generate,update_ms` rows here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

#[derive(Serialize)]
struct FrameLine {
    frame: u32,
    bytes_in: u64,
    nodes_in_cut: usize,
    points_to_generate: u64,
    update_ms: f64,
    payload_bytes: usize,
    ops: usize,
    splits: usize,
    merges: usize,
    converged: bool,
    apply_ms: f64,
    resumes: u32,
}

#[derive(Serialize)]
struct SummaryLine {
    summary: bool,
    model: String,
    path: String,
    size: [u32; 2],
    frames: u32,
    startup_bytes_in: u64,
    startup_ms: f64,
    total_bytes_in: u64,
    frame_bytes_in: u64,
    mean_bytes_per_frame: f64,
    max_bytes_per_frame: u64,
    total_bytes_out: u64,
    final_cut: usize,
    max_cut: usize,
    mean_points_to_generate: f64,
    mean_update_ms: f64,
    max_update_ms: f64,
    frames_not_converged: u32,
    /// Reconnections continued with Resume after a lost link.
    resumes: u32,
    /// Node payload received again for nodes already held (0 unless a Resume was refused).
    resent_payload_bytes: u64,
}

fn session_of(stream: &RemoteSession) -> anyhow::Result<&cas_client::session::ClientSession> {
    stream.session().context("the session has no model open")
}

pub async fn run(args: ProbeArgs) -> anyhow::Result<()> {
    let a = &args.stream;
    let mut stream = RemoteSession::open(&a.server, &a.model, "cas-desktop probe").await?;
    let retry = Retry::default();
    let pace = (a.fps > 0.0).then(|| Duration::from_secs_f64(1.0 / a.fps));
    let mut next_at = Instant::now();
    let mut frame_bytes = 0u64;
    let mut max_bytes = 0u64;
    let mut max_cut = session_of(&stream)?.cut_len();
    let mut points_sum = 0u64;
    let mut update_ms_sum = 0.0;
    let mut max_update_ms = 0.0f64;
    let mut not_converged = 0u32;
    let mut csv = match &args.csv {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut w = std::io::BufWriter::new(file);
            writeln!(
                w,
                "frame,bytes_in,nodes_in_cut,points_to_generate,update_ms"
            )?;
            Some(w)
        }
        None => None,
    };
    for frame in 0..a.path.frames {
        if let Some(pace) = pace {
            tokio::time::sleep_until(next_at.into()).await;
            next_at += pace;
        }
        let camera = a
            .path
            .camera(frame, stream.frame().context("no model open")?);
        let stats = stream
            .step_resuming(camera, a.size, a.mode, a.budget, &retry)
            .await?;
        let points = session_of(&stream)?.points_to_generate(&camera, a.size);
        let line = FrameLine {
            frame,
            bytes_in: stats.bytes_in,
            nodes_in_cut: stats.nodes_in_cut,
            points_to_generate: points,
            update_ms: round3(stats.update_ms),
            payload_bytes: stats.payload_bytes,
            ops: stats.ops,
            splits: stats.splits,
            merges: stats.merges,
            converged: stats.converged,
            apply_ms: round3(stats.apply_ms),
            resumes: stats.resumes,
        };
        println!("{}", serde_json::to_string(&line)?);
        if let Some(w) = &mut csv {
            writeln!(
                w,
                "{frame},{},{},{points},{:.3}",
                stats.bytes_in, stats.nodes_in_cut, stats.update_ms
            )?;
        }
        frame_bytes += stats.bytes_in;
        max_bytes = max_bytes.max(stats.bytes_in);
        max_cut = max_cut.max(stats.nodes_in_cut);
        points_sum += points;
        update_ms_sum += stats.update_ms;
        max_update_ms = max_update_ms.max(stats.update_ms);
        not_converged += u32::from(!stats.converged);
    }
    let frames = a.path.frames;
    let summary = SummaryLine {
        summary: true,
        model: a.model.clone(),
        path: a.path.to_string(),
        size: a.size,
        frames,
        startup_bytes_in: stream.startup_bytes_in,
        startup_ms: round3(stream.startup_ms),
        total_bytes_in: stream.bytes_in(),
        frame_bytes_in: frame_bytes,
        mean_bytes_per_frame: round3(frame_bytes as f64 / f64::from(frames)),
        max_bytes_per_frame: max_bytes,
        total_bytes_out: stream.bytes_out(),
        final_cut: session_of(&stream)?.cut_len(),
        max_cut,
        mean_points_to_generate: round3(points_sum as f64 / f64::from(frames)),
        mean_update_ms: round3(update_ms_sum / f64::from(frames)),
        max_update_ms: round3(max_update_ms),
        frames_not_converged: not_converged,
        resumes: stream.resumes,
        resent_payload_bytes: stream.resent_payload_bytes,
    };
    println!("{}", serde_json::to_string(&summary)?);
    if let Some(mut w) = csv {
        w.flush()?;
    }
    stream.close().await;
    Ok(())
}

fn round3(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}
