//! `cas-bench attack`: the hostile-input campaign against a running server, with a
//! legitimate client orbiting the model throughout. Each case (see [`cases::CASES`]) sends
//! what a hostile or broken peer would; the report counts the inputs tried, how many the
//! server handled as it must (closed, refused with an error, answered without the file), the
//! legitimate client's update latency and failures during the case, and whether the server
//! was still alive after it (a fresh session opens; with `--server-pid`, the process exists).
//! Loopback only, bounded in connections and time.

mod cases;
mod raw;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use cas_client::camera_path::{CameraPath, PathKind, UpAxis};
use cas_client::remote::RemoteSession;
use cas_protocol::msg::ViewMode;
use clap::Args;
use serde::Serialize;

pub use cases::CASES;

/// Run the hostile-input campaign against a local server while a client orbits.
#[derive(Args, Debug, Clone)]
pub struct AttackArgs {
    /// The server's raw transport, HOST:PORT (loopback).
    #[arg(long, value_name = "ADDR")]
    pub tcp: SocketAddr,
    /// Its HTTP listener (static files and /ws), HOST:PORT (loopback); without it the HTTP
    /// and WebSocket cases are skipped.
    #[arg(long, value_name = "ADDR")]
    pub http: Option<SocketAddr>,
    /// The model the legitimate client orbits and the cases open.
    #[arg(long)]
    pub model: String,
    /// The server's process id: after every case, check that it still runs.
    #[arg(long)]
    pub server_pid: Option<u32>,
    /// Only these cases (comma-separated names; default: all).
    #[arg(long, value_delimiter = ',')]
    pub cases: Vec<String>,
    /// Scale of every case's connection and message counts (1 = the full campaign).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// How long a case waits for the server to drop a stalled peer, seconds (set it above
    /// the server's --frame-timeout-s).
    #[arg(long, default_value_t = 12.0)]
    pub patience_s: f64,
    /// A case that ends sooner runs again until this many seconds have passed, so the
    /// legitimate client is timed under it.
    #[arg(long, default_value_t = 3.0)]
    pub min_case_s: f64,
    /// Write the rows as CSV here too.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// One case's row of the report.
#[derive(Clone, Debug, Serialize)]
pub struct CaseRow {
    pub case: String,
    pub tried: u64,
    pub handled: u64,
    pub seconds: f64,
    pub legit_updates: u64,
    pub legit_failures: u64,
    pub legit_p50_ms: f64,
    pub legit_p99_ms: f64,
    pub legit_max_ms: f64,
    pub server_alive: bool,
    pub note: String,
}

/// The campaign's result.
#[derive(Clone, Debug, Serialize)]
pub struct AttackReport {
    pub rows: Vec<CaseRow>,
    pub inputs_tried: u64,
    pub crashes: u64,
    pub legit_failures: u64,
}

/// The legitimate client's samples: when each update finished and its latency (`None`: the
/// step failed and the client reopened).
type Samples = Arc<Mutex<Vec<(Instant, Option<f64>)>>>;

fn check_loopback(addr: &SocketAddr) -> anyhow::Result<()> {
    if !addr.ip().is_loopback() {
        bail!("{addr} is not a loopback address: the attack suite only targets this machine");
    }
    Ok(())
}

pub async fn run(args: &AttackArgs) -> anyhow::Result<AttackReport> {
    check_loopback(&args.tcp)?;
    if let Some(http) = &args.http {
        check_loopback(http)?;
    }
    let in_range = (0.0..=1.0).contains(&args.scale)
        && args.scale > 0.0
        && (0.0..=120.0).contains(&args.patience_s)
        && args.patience_s > 0.0
        && (0.0..=60.0).contains(&args.min_case_s);
    if !in_range {
        bail!("--scale must be in (0, 1], --patience-s in (0, 120] and --min-case-s in [0, 60]");
    }
    let names: Vec<&str> = if args.cases.is_empty() {
        CASES.iter().map(|c| c.0).collect()
    } else {
        for name in &args.cases {
            if !CASES.iter().any(|c| c.0 == name) {
                bail!(
                    "no attack case {name:?} (cases: {})",
                    CASES.iter().map(|c| c.0).collect::<Vec<_>>().join(", ")
                );
            }
        }
        args.cases.iter().map(String::as_str).collect()
    };
    let url = format!("tcp://{}", args.tcp);
    let target = cases::Target {
        tcp: args.tcp,
        http: args.http,
        model: args.model.clone(),
        scale: args.scale,
        patience: Duration::from_secs_f64(args.patience_s),
    };
    let samples: Samples = Arc::default();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let legit = tokio::spawn(legit_client(
        url.clone(),
        args.model.clone(),
        Arc::clone(&samples),
        Arc::clone(&stop),
    ));
    // The client's first, full refinement is not part of any case.
    tokio::time::sleep(Duration::from_secs(1)).await;

    let mut rows = Vec::new();
    for name in names {
        let started = Instant::now();
        let limit = Duration::from_secs_f64(3.0 * args.patience_s + 60.0);
        let mut outcome = cases::Outcome::default();
        let mut runs = 0u32;
        while runs == 0 || started.elapsed().as_secs_f64() < args.min_case_s {
            runs += 1;
            match tokio::time::timeout(limit, cases::run(name, &target)).await {
                Ok(Ok(o)) => {
                    outcome.tried += o.tried;
                    outcome.handled += o.handled;
                    outcome.note = o.note;
                }
                Ok(Err(e)) => {
                    outcome.note = format!("case stopped: {e:#}");
                    break;
                }
                Err(_) => {
                    outcome.note = format!("case ran past {:.0} s", limit.as_secs_f64());
                    break;
                }
            }
        }
        if runs > 1 {
            outcome.note = format!("{runs} runs; {}", outcome.note);
        }
        let ended = Instant::now();
        let server_alive = alive(&url, &args.model, args.server_pid).await;
        let during: Vec<Option<f64>> = samples
            .lock()
            .map_err(|_| anyhow::anyhow!("the sample list is poisoned"))?
            .iter()
            .filter(|(at, _)| *at >= started && *at <= ended)
            .map(|(_, ms)| *ms)
            .collect();
        let mut ms: Vec<f64> = during.iter().flatten().copied().collect();
        ms.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            if ms.is_empty() {
                f64::NAN
            } else {
                ms[((ms.len() - 1) as f64 * p).round() as usize]
            }
        };
        let row = CaseRow {
            case: name.to_owned(),
            tried: outcome.tried,
            handled: outcome.handled,
            seconds: (ended - started).as_secs_f64(),
            legit_updates: ms.len() as u64,
            legit_failures: during.iter().filter(|m| m.is_none()).count() as u64,
            legit_p50_ms: pct(0.5),
            legit_p99_ms: pct(0.99),
            legit_max_ms: ms.last().copied().unwrap_or(f64::NAN),
            server_alive,
            note: outcome.note,
        };
        eprintln!(
            "{:<20} {:>6} tried {:>6} handled  legit p99 {:>7.1} ms  {}",
            row.case,
            row.tried,
            row.handled,
            row.legit_p99_ms,
            if row.server_alive {
                "alive"
            } else {
                "SERVER DOWN"
            }
        );
        let down = !row.server_alive;
        rows.push(row);
        if down {
            break;
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = legit.await;
    let report = AttackReport {
        inputs_tried: rows.iter().map(|r| r.tried).sum(),
        crashes: rows.iter().filter(|r| !r.server_alive).count() as u64,
        legit_failures: rows.iter().map(|r| r.legit_failures).sum(),
        rows,
    };
    if let Some(path) = &args.csv {
        write_csv(&report, path)?;
    }
    Ok(report)
}

/// Orbits the model at 10 Views a second until `stop`, reopening after a failed step.
async fn legit_client(
    url: String,
    model: String,
    samples: Samples,
    stop: Arc<std::sync::atomic::AtomicBool>,
) {
    let path = CameraPath {
        kind: PathKind::Orbit {
            distance_radii: 2.5,
        },
        frames: 120,
        up: UpAxis::Y,
    };
    let mut session: Option<RemoteSession> = None;
    let mut frame = 0u32;
    let period = Duration::from_millis(100);
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let tick = Instant::now();
        if session.is_none() {
            session = RemoteSession::open(&url, &model, "attack-legit").await.ok();
        }
        let Some(s) = session.as_mut() else {
            push(&samples, None);
            tokio::time::sleep(period).await;
            continue;
        };
        let Some(model_frame) = s.frame().copied() else {
            session = None;
            continue;
        };
        let camera = path.camera(frame % path.frames, &model_frame);
        frame += 1;
        match s
            .step(camera, [512, 512], ViewMode::ViewDependent, None)
            .await
        {
            Ok(stats) => push(&samples, Some(stats.update_ms)),
            Err(_) => {
                push(&samples, None);
                session = None;
            }
        }
        tokio::time::sleep(period.saturating_sub(tick.elapsed())).await;
    }
    if let Some(s) = session {
        s.close().await;
    }
}

fn push(samples: &Samples, sample: Option<f64>) {
    if let Ok(mut list) = samples.lock() {
        list.push((Instant::now(), sample));
    }
}

/// A fresh session opens within 10 s, and the process (if named) still exists.
async fn alive(url: &str, model: &str, pid: Option<u32>) -> bool {
    if let Some(pid) = pid
        && !std::path::Path::new(&format!("/proc/{pid}")).exists()
    {
        return false;
    }
    for _ in 0..5 {
        let open = RemoteSession::open(url, model, "attack-check");
        if let Ok(Ok(s)) = tokio::time::timeout(Duration::from_secs(10), open).await {
            s.close().await;
            return true;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    false
}

fn write_csv(report: &AttackReport, path: &PathBuf) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    writeln!(
        out,
        "case,tried,handled,seconds,legit_updates,legit_failures,legit_p50_ms,legit_p99_ms,legit_max_ms,server_alive,note"
    )?;
    for r in &report.rows {
        writeln!(
            out,
            "{},{},{},{:.2},{},{},{:.2},{:.2},{:.2},{},\"{}\"",
            r.case,
            r.tried,
            r.handled,
            r.seconds,
            r.legit_updates,
            r.legit_failures,
            r.legit_p50_ms,
            r.legit_p99_ms,
            r.legit_max_ms,
            r.server_alive,
            r.note.replace('"', "'")
        )?;
    }
    Ok(())
}

/// The report as a Markdown table.
pub fn markdown(report: &AttackReport) -> String {
    let mut s = String::from(
        "| case | what | tried | handled | legit updates | legit failures | legit p50 / p99 / max ms | server | note |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &report.rows {
        let what = CASES.iter().find(|c| c.0 == r.case).map_or("", |c| c.1);
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} / {:.1} / {:.1} | {} | {} |\n",
            r.case,
            what,
            r.tried,
            r.handled,
            r.legit_updates,
            r.legit_failures,
            r.legit_p50_ms,
            r.legit_p99_ms,
            r.legit_max_ms,
            if r.server_alive { "alive" } else { "**down**" },
            r.note
        ));
    }
    s.push_str(&format!(
        "\n{} cases, {} inputs tried, {} crashes, {} failed legitimate updates.\n",
        report.rows.len(),
        report.inputs_tried,
        report.crashes,
        report.legit_failures
    ));
    s
}
