//! Any replica resumes any client (§5.2.2's stateless server): three `cas-server` processes
//! behind a real HAProxy (TCP mode, health checks on `/healthz`), a `cas-desktop probe`
//! orbiting the bunny through it at 10 Views/s. One replica is killed with SIGKILL mid-orbit
//! and another drained with SIGTERM (it says Bye); the probe goes on through the balancer on
//! a survivor, resuming each time: every frame answered, the cut digest checked on every
//! Update by the probe itself, and no node payload it held sent again. The reconnect gap
//! (the update time of the frame that resumed) is printed. Needs haproxy and the built
//! binaries; without them the test says so and returns, unless `CAS_WINDOW_REQUIRED=1` (CI).

mod render_common;

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use render_common::{data_or_shared, desktop_binary, server_binary};

const FRAMES: u32 = 60;

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn lines(pipe: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// A replica on loopback port 0; its TCP and HTTP addresses as it announces them.
struct Replica {
    proc: Proc,
    tcp: SocketAddr,
    http: SocketAddr,
}

fn replica(bin: &Path, archive: &Path) -> Replica {
    let mut child = Command::new(bin)
        .env("RUST_BACKTRACE", "0")
        .args(["-q", "serve"])
        .arg(archive)
        .args(["--tcp", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start cas-server");
    let out = lines(child.stdout.take().expect("stdout"));
    let (mut tcp, mut http) = (None, None);
    while tcp.is_none() || http.is_none() {
        let line = out
            .recv_timeout(Duration::from_secs(60))
            .expect("replica announced");
        if let Some(rest) = line.strip_prefix("TCP clients: tcp://") {
            tcp = rest.trim().parse().ok();
        }
        if let Some(rest) = line.strip_prefix("browser: http://") {
            http = rest.split('/').next().and_then(|a| a.parse().ok());
        }
    }
    Replica {
        proc: Proc(child),
        tcp: tcp.expect("tcp"),
        http: http.expect("http"),
    }
}

/// Sessions open on a replica, from its `/metrics`; 0 when it no longer answers.
fn sessions(replica: &Replica) -> u64 {
    use std::io::{Read, Write};
    let Ok(mut s) = std::net::TcpStream::connect(replica.http) else {
        return 0;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = write!(s, "GET /metrics HTTP/1.0\r\n\r\n");
    let mut body = String::new();
    let _ = s.read_to_string(&mut body);
    body.lines()
        .find_map(|l| l.strip_prefix("cas_sessions ")?.trim().parse().ok())
        .unwrap_or(0)
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

/// The shipped `deploy/haproxy.cfg` with this test's addresses: its frontends bound to
/// loopback ports, each backend's servers replaced by the replicas, and health checks every
/// 200 ms so a killed replica is out within the test's frames. Every line it rewrites must be
/// in the file, so the shipped configuration cannot drift from the one tested.
fn haproxy(dir: &Path, port: u16, replicas: &[Replica]) -> Proc {
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/haproxy.cfg"),
    )
    .expect("deploy/haproxy.cfg");
    let http_port = free_port();
    let mut config = String::new();
    let mut backend = "";
    let mut servers_written = false;
    let mut rewritten = [false; 4];
    for line in shipped.lines() {
        let trimmed = line.trim();
        if let Some(name) = trimmed.strip_prefix("backend ") {
            backend = if name.ends_with("_tcp") {
                "tcp"
            } else {
                "http"
            };
            servers_written = false;
        }
        if trimmed == "bind :7878" {
            config += &format!("  bind 127.0.0.1:{port}\n");
            rewritten[0] = true;
        } else if trimmed == "bind :8080" {
            config += &format!("  bind 127.0.0.1:{http_port}\n");
            rewritten[1] = true;
        } else if trimmed.starts_with("default-server ") {
            config += &trimmed.replace("inter 2s fall 2 rise 2", "inter 200ms fall 1 rise 1");
            config += "\n";
            rewritten[2] = trimmed.contains("inter 2s fall 2 rise 2");
        } else if trimmed.starts_with("server cas-") {
            rewritten[3] = true;
            if !servers_written {
                for (i, r) in replicas.iter().enumerate() {
                    config += &match backend {
                        "tcp" => format!("  server r{i} {} check port {}\n", r.tcp, r.http.port()),
                        _ => format!("  server r{i} {} check\n", r.http),
                    };
                }
                servers_written = true;
            }
        } else {
            config += line;
            config += "\n";
        }
    }
    assert_eq!(rewritten, [true; 4], "deploy/haproxy.cfg changed shape");
    let path = dir.join("haproxy.cfg");
    std::fs::write(&path, config).expect("write config");
    let child = Command::new("haproxy")
        .arg("-db")
        .arg("-f")
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start haproxy");
    Proc(child)
}

fn tools() -> Option<(PathBuf, PathBuf)> {
    let found = (
        server_binary(),
        desktop_binary(),
        Command::new("haproxy").arg("-v").output().is_ok(),
    );
    match found {
        (Some(server), Some(desktop), true) => Some((server, desktop)),
        (server, desktop, haproxy) => {
            let note = format!(
                "failover test skipped: cas-server built {}, cas-desktop built {}, haproxy {}",
                server.is_some(),
                desktop.is_some(),
                haproxy
            );
            assert!(
                !std::env::var("CAS_WINDOW_REQUIRED").is_ok_and(|v| v == "1"),
                "{note} (CAS_WINDOW_REQUIRED=1)"
            );
            println!("{note}");
            None
        }
    }
}

fn signal(proc: &Proc, name: &str) {
    let status = Command::new("kill")
        .args([name, &proc.0.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
}

#[test]
fn a_client_moves_between_replicas_behind_haproxy_without_resending_nodes() {
    let Some((server_bin, desktop_bin)) = tools() else {
        return;
    };
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let archive = dir.path().join("bunny.cas");
    let options = cas_server::cli::build::BuildOptions {
        params: cas_server::sp::BuildParams::default(),
        import: cas_server::import::ImportOptions::default(),
        point_map: false,
    };
    cas_server::cli::build::build_archive(
        &[source],
        &options,
        &archive,
        &cas_server::cli::progress::NoProgress,
    )
    .expect("build");
    let mut replicas: Vec<Replica> = (0..3).map(|_| replica(&server_bin, &archive)).collect();
    let port = free_port();
    let _balancer = haproxy(dir.path(), port, &replicas);
    // The balancer is up once it forwards a connection to a replica.
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "haproxy did not come up");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(600));

    let mut probe = Command::new(&desktop_bin)
        .env("RUST_BACKTRACE", "0")
        .args(["probe", "--server", &format!("tcp://127.0.0.1:{port}")])
        .args(["--model", "bunny", "--path", &format!("orbit:3,{FRAMES}")])
        .args(["--size", "512x512", "--fps", "10"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start probe");
    let out = lines(probe.stdout.take().expect("stdout"));
    let err = lines(probe.stderr.take().expect("stderr"));
    let probe = Proc(probe);

    let mut frames = Vec::new();
    let mut summary = None;
    let mut killed = false;
    let mut drained = false;
    while summary.is_none() {
        let Ok(line) = out.recv_timeout(Duration::from_secs(120)) else {
            let stderr: Vec<String> = err.try_iter().collect();
            panic!(
                "probe went quiet after {} frames: {stderr:#?}",
                frames.len()
            );
        };
        let v: serde_json::Value = serde_json::from_str(&line).expect("probe JSON");
        if v["summary"].as_bool() == Some(true) {
            summary = Some(v);
            continue;
        }
        frames.push(v);
        let holder = || {
            replicas
                .iter()
                .position(|r| sessions(r) > 0)
                .expect("a replica holds the session")
        };
        if frames.len() == 15 && !killed {
            let i = holder();
            signal(&replicas[i].proc, "-KILL");
            replicas.remove(i);
            killed = true;
        } else if frames.len() == 35 && !drained {
            let i = holder();
            signal(&replicas[i].proc, "-TERM");
            drained = true;
        }
    }
    let summary = summary.expect("summary");
    drop(probe);
    assert!(killed && drained);
    assert_eq!(summary["frames"], FRAMES, "{summary}");
    assert_eq!(summary["resumes"], 2, "{summary}");
    assert_eq!(summary["resent_payload_bytes"], 0, "{summary}");
    assert!(
        summary["final_cut"].as_u64().is_some_and(|c| c > 100),
        "{summary}"
    );
    // The frames that resumed, and what the reconnect cost them.
    let mut gaps = Vec::new();
    let mut resumes = 0;
    for f in &frames {
        let now = f["resumes"].as_u64().unwrap_or(0);
        if now > resumes {
            gaps.push(f["update_ms"].as_f64().unwrap_or(f64::NAN));
        }
        resumes = now;
    }
    assert_eq!(gaps.len(), 2, "{frames:#?}");
    println!("reconnect gaps (kill -9, SIGTERM drain): {gaps:?} ms");
}
