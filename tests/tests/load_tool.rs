//! `cas-bench load` end to end against an in-process server (bunny, loopback port 0): its
//! report agrees with the server's own `/metrics` about how many updates were served, the
//! per-update CSV holds every timed update, and the pause meter ran. Needs the built
//! `cas-bench` binary next to this test's target directory (`cargo build -p cas-bench`);
//! without it the test says so and returns, unless `CAS_WINDOW_REQUIRED=1` (CI, which builds
//! the tools' binaries) says it must run.

mod render_common;

use std::path::Path;
use std::process::Command;

use render_common::*;

/// `cas-bench load` against `server` on bunny's orbit, `clients` sessions for `seconds`.
fn load(bin: &Path, server: &RenderServer, clients: &str, seconds: &str) -> Command {
    let mut cmd = Command::new(bin);
    cmd.args(["load", "--server", &server.url(), "--model", "bunny"])
        .args(["--path", "orbit:2.5,30", "--size", "256x256"])
        .args(["--clients", clients, "--seconds", seconds]);
    cmd
}

#[test]
fn load_reports_client_and_server_latency_for_the_same_updates() {
    let Some(bin) = bench_binary() else {
        assert!(
            !std::env::var("CAS_WINDOW_REQUIRED").is_ok_and(|v| v == "1"),
            "the cas-bench binary is not built (CAS_WINDOW_REQUIRED=1)"
        );
        println!("the cas-bench binary is not built; skipping");
        return;
    };
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("latencies.csv");
    let metrics = format!("http://{}/metrics", server.http_addr);
    let out = load(&bin, &server, "3", "1.5")
        .args(["--fps", "10", "--metrics", &metrics])
        .arg("--latencies")
        .arg(&csv)
        .arg("--pause-meter")
        .output()
        .expect("run cas-bench load");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "load failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    let field = |name: &str| {
        report[name]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}: {report}"))
    };
    let updates = field("updates");
    // 3 clients × 1.5 s × 10 Views/s, each answered.
    assert!((30.0..=48.0).contains(&updates), "{report}");
    assert_eq!(field("failed_clients"), 0.0);
    // The server counted exactly the timed updates (its scrapes bracket them).
    assert_eq!(field("server_updates"), updates, "{report}");
    let (p50, p99) = (
        field("server_p50_update_ms_at_most"),
        field("server_p99_update_ms_at_most"),
    );
    assert!(p50 > 0.0 && p50 <= p99, "{report}");
    assert!(field("slow_updates") <= updates);
    assert!(field("pause_meter_ticks") > 0.0, "{report}");
    let rows = std::fs::read_to_string(&csv).expect("latencies CSV");
    let mut lines = rows.lines();
    assert_eq!(lines.next(), Some("client,sent_s,update_ms"));
    let mut clients = std::collections::BTreeSet::new();
    let mut count = 0.0;
    for line in lines {
        let cols: Vec<f64> = line.split(',').map(|c| c.parse().expect(line)).collect();
        assert_eq!(cols.len(), 3, "{line}");
        assert!(cols[1] >= 0.0 && cols[1] < 1.6 && cols[2] > 0.0, "{line}");
        clients.insert(cols[0] as u32);
        count += 1.0;
    }
    assert_eq!(count, updates);
    assert_eq!(clients.len(), 3);
    // A refused metrics URL is a clear error, not a report without its figures.
    let refused = load(&bin, &server, "1", "0.2")
        .args(["--metrics", "http://10.0.0.1:9/metrics"])
        .output()
        .expect("run cas-bench load");
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("loopback"));
}
