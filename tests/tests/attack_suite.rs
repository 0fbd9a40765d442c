//! `cas-bench attack` end to end, at a small scale: a real `cas-server` process (bunny, short
//! handshake and frame deadlines, an Origin allow-list) takes every hostile case while the
//! suite's legitimate client orbits. The server must stay up through all of them, the client
//! must lose no update, and every case whose inputs all have one right answer (closed,
//! refused, a 4xx) must get it for each input. Needs the built `cas-server` and `cas-bench`
//! binaries; without them the test says so and returns, unless `CAS_WINDOW_REQUIRED=1` (CI).

mod render_common;

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use render_common::{bench_binary, data_or_shared, server_binary};

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Cases whose every input has one right answer; the others (floods, half-open readers,
/// OpenModel loops) are measured, not judged input by input.
const STRICT: [&str; 14] = [
    "garbage",
    "wrong_version",
    "oversize_frame",
    "empty_frame",
    "malformed_messages",
    "slowloris",
    "silent_sockets",
    "bad_cameras",
    "bogus_resumes",
    "protocol_misuse",
    "path_traversal",
    "http_garbage",
    "websocket_abuse",
    "connection_flood",
];

#[test]
fn the_server_outlives_every_attack_case_and_the_legitimate_client_loses_nothing() {
    let (Some(server_bin), Some(bench_bin)) = (server_binary(), bench_binary()) else {
        assert!(
            !std::env::var("CAS_WINDOW_REQUIRED").is_ok_and(|v| v == "1"),
            "cas-server or cas-bench is not built (CAS_WINDOW_REQUIRED=1)"
        );
        println!("attack suite skipped: build cas-server and cas-bench first");
        return;
    };
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let archive = dir.path().join("bunny.cas");
    cas_server::cli::build::build_archive(
        &[source],
        &cas_server::cli::build::BuildOptions {
            params: cas_server::sp::BuildParams::default(),
            import: cas_server::import::ImportOptions::default(),
            point_map: false,
        },
        &archive,
        &cas_server::cli::progress::NoProgress,
    )
    .expect("build bunny");
    let mut child = Command::new(&server_bin)
        .env("RUST_BACKTRACE", "0")
        .args(["-q", "serve"])
        .arg(&archive)
        .args(["--tcp", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--frame-timeout-s", "2", "--handshake-timeout-s", "2"])
        .args(["--allow-origin", "http://localhost"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start cas-server");
    let pid = child.id();
    let out = BufReader::new(child.stdout.take().expect("stdout"));
    let server = Proc(child);
    let (mut tcp, mut http): (Option<SocketAddr>, Option<SocketAddr>) = (None, None);
    let mut lines = out.lines();
    while tcp.is_none() || http.is_none() {
        let line = lines
            .next()
            .expect("the server announced its addresses")
            .expect("a line");
        if let Some(rest) = line.strip_prefix("TCP clients: tcp://") {
            tcp = rest.trim().parse().ok();
        }
        if let Some(rest) = line.strip_prefix("browser: http://") {
            http = rest.split('/').next().and_then(|a| a.parse().ok());
        }
    }
    // Keep reading the server's stdout so it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    let csv = dir.path().join("attack.csv");
    let run = Command::new(&bench_bin)
        .args(["attack", "--model", "bunny", "--scale", "0.05"])
        .args(["--patience-s", "3", "--min-case-s", "0.5"])
        .arg("--tcp")
        .arg(tcp.expect("tcp").to_string())
        .arg("--http")
        .arg(http.expect("http").to_string())
        .arg("--server-pid")
        .arg(pid.to_string())
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("run cas-bench attack");
    let stdout = String::from_utf8_lossy(&run.stdout);
    println!("{stdout}");
    assert!(
        run.status.success(),
        "the attack suite failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows = std::fs::read_to_string(&csv).expect("the CSV");
    let mut cases = 0;
    for line in rows.lines().skip(1) {
        let cols: Vec<&str> = line.splitn(11, ',').collect();
        let (case, tried, handled) = (cols[0], cols[1], cols[2]);
        assert_eq!(cols[9], "true", "the server was down after {case}");
        assert_eq!(cols[5], "0", "the legitimate client failed during {case}");
        assert_ne!(tried, "0", "{case} tried nothing: {line}");
        if STRICT.contains(&case) {
            assert_eq!(tried, handled, "{case}: {line}");
        }
        cases += 1;
    }
    assert_eq!(cases, cas_bench::attack::CASES.len(), "{rows}");
    assert!(
        std::path::Path::new(&format!("/proc/{pid}")).exists(),
        "the server process is gone"
    );
    drop(server);
    std::thread::sleep(Duration::from_millis(10));
}
