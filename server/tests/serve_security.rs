//! `cas-server serve --tls-cert --tls-key` as a process: it announces `tls://`, reloads its
//! certificate on SIGHUP and keeps the old one when the new files are broken, and refuses
//! half a pair or an unreadable file with a clear error. `cas-server token` mints tokens the
//! server's key verifies, and refuses a short key. A corrupt or truncated archive is refused
//! at start-up by name; one replaced or truncated under a running server changes nothing it
//! serves (archives are read whole when they load).

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

fn bin() -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_cas-server"));
    command.env("RUST_BACKTRACE", "0");
    command
}

/// A small archive (points on a sphere), built by the binary.
fn archive(dir: &Path) -> PathBuf {
    let input = dir.join("sphere.xyz");
    let mut text = String::new();
    for i in 0..2000 {
        let t = i as f64 * 2.399_963;
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / 2000.0;
        let r = (1.0 - z * z).sqrt();
        text += &format!("{} {} {}\n", r * t.cos(), r * t.sin(), z);
    }
    std::fs::write(&input, text).unwrap();
    let out = dir.join("sphere.cas");
    let status = bin()
        .args(["-q", "build"])
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    out
}

fn self_signed(dir: &Path) -> (PathBuf, PathBuf) {
    let key = rcgen::KeyPair::generate().unwrap();
    let params = rcgen::CertificateParams::new(vec!["localhost".to_owned()]).unwrap();
    let cert = params.self_signed(&key).unwrap();
    let (cert_path, key_path) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_path, cert.pem()).unwrap();
    std::fs::write(&key_path, key.serialize_pem()).unwrap();
    (cert_path, key_path)
}

/// Lines of a child's pipe, read on a thread.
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

fn wait_for(rx: &mpsc::Receiver<String>, needle: &str) -> String {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let mut seen = Vec::new();
    while let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(line) if line.contains(needle) => return line,
            Ok(line) => seen.push(line),
            Err(_) => break,
        }
    }
    panic!("no line with {needle:?}; saw {seen:#?}");
}

struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn hang_up(child: &Child) {
    let status = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

#[test]
fn serve_reloads_its_certificate_on_sighup() {
    let dir = tempfile::tempdir().unwrap();
    let archive = archive(dir.path());
    let (cert, key) = self_signed(dir.path());
    let mut child = bin()
        .env("RUST_LOG", "info")
        .arg("serve")
        .arg(&archive)
        .args(["--no-http", "--tcp", "127.0.0.1:0", "--tls-cert"])
        .arg(&cert)
        .arg("--tls-key")
        .arg(&key)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = lines(child.stdout.take().unwrap());
    let stderr = lines(child.stderr.take().unwrap());
    let server = Server(child);
    assert!(wait_for(&stdout, "TCP clients:").contains("tls://127.0.0.1:"));

    self_signed(dir.path());
    hang_up(&server.0);
    wait_for(&stderr, "TLS certificate reloaded");

    std::fs::write(&key, "not a key").unwrap();
    hang_up(&server.0);
    let line = wait_for(&stderr, "TLS reload failed");
    assert!(
        line.contains("keeping the old certificate") && line.contains("key.pem"),
        "{line}"
    );
    assert!(server.0.id() > 0);
}

#[test]
fn serve_refuses_half_a_pair_and_unreadable_files() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, _key) = self_signed(dir.path());
    let out = bin()
        .args(["serve", "x.cas", "--tls-cert"])
        .arg(&cert)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tls-key"));

    let archive = archive(dir.path());
    let missing = dir.path().join("nowhere.pem");
    let out = bin()
        .arg("serve")
        .arg(&archive)
        .args(["--no-http", "--tcp", "127.0.0.1:0", "--tls-cert"])
        .arg(&missing)
        .arg("--tls-key")
        .arg(&missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("nowhere.pem") && !err.contains("panicked"),
        "{err}"
    );
}

#[test]
fn token_mints_what_the_key_verifies_and_refuses_short_keys() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("token.key");
    std::fs::write(&key, [9u8; 32]).unwrap();
    let out = bin()
        .args(["token", "--model", "bunny", "--ttl", "2h", "--key"])
        .arg(&key)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8(out.stdout).unwrap();
    let verifier = cas_server::net::token::TokenKey::load(&key).unwrap();
    let now = std::time::SystemTime::now();
    let grant = verifier.verify(Some(token.trim()), now).unwrap();
    assert!(grant.allows("bunny") && !grant.allows("lion"));
    let lifetime =
        grant.expires_unix_s - now.duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
    assert!((7190..=7200).contains(&lifetime), "{lifetime}");

    std::fs::write(&key, [9u8; 16]).unwrap();
    let out = bin()
        .args(["token", "--model", "bunny", "--key"])
        .arg(&key)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("16 bytes") && err.contains("at least 32"),
        "{err}"
    );
    let out = bin()
        .args(["token", "--model", "bunny", "--ttl", "2y", "--key"])
        .arg(&key)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// One session over raw TCP: Hello, OpenModel, and the first Update's cut length.
fn open_session(addr: &str) -> u32 {
    use cas_protocol::msg::{ClientMsg, ServerMsg, decode_server, encode_client};
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut out = cas_protocol::stream_header::header().to_vec();
    for msg in [
        ClientMsg::hello("fault test"),
        ClientMsg::OpenModel {
            name: "sphere".into(),
        },
    ] {
        cas_protocol::frame::write_frame(&encode_client(&msg).unwrap(), &mut out).unwrap();
    }
    stream.write_all(&out).unwrap();
    let mut data = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        let n = stream.read(&mut buf).unwrap();
        assert!(n > 0, "the server closed before the first Update");
        data.extend_from_slice(&buf[..n]);
        let mut rest = &data[cas_protocol::stream_header::HEADER_BYTES.min(data.len())..];
        while let Ok((payload, used)) = cas_protocol::frame::parse(rest) {
            if let ServerMsg::Update(update) = decode_server(payload).unwrap() {
                return update.cut_len;
            }
            rest = &rest[used..];
        }
    }
}

#[test]
fn corrupt_archives_are_refused_at_start_and_ignored_once_loaded() {
    let dir = tempfile::tempdir().unwrap();
    let good = archive(dir.path());
    let bytes = std::fs::read(&good).unwrap();
    // At start-up: a flipped byte in the records and a truncated file, each named.
    let flipped = dir.path().join("flipped.cas");
    let mut corrupt = bytes.clone();
    let middle = corrupt.len() / 2;
    corrupt[middle] ^= 0x40;
    std::fs::write(&flipped, &corrupt).unwrap();
    let truncated = dir.path().join("truncated.cas");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    for bad in [&flipped, &truncated] {
        let out = bin()
            .arg("serve")
            .arg(bad)
            .args(["--no-http", "--tcp", "127.0.0.1:0"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{} was served", bad.display());
        assert!(
            stderr.contains(bad.file_name().unwrap().to_str().unwrap()),
            "the error does not name the file: {stderr}"
        );
    }
    // Under a running server: the file truncated, then replaced by garbage.
    let mut child = bin()
        .arg("serve")
        .arg(&good)
        .args(["--no-http", "--tcp", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = lines(child.stdout.take().unwrap());
    let server = Server(child);
    let line = wait_for(&stdout, "TCP clients:");
    let addr = line.rsplit("tcp://").next().unwrap().trim().to_owned();
    let before = open_session(&addr);
    std::fs::write(&good, &bytes[..64]).unwrap();
    assert_eq!(open_session(&addr), before);
    std::fs::write(&good, vec![0xa5u8; bytes.len()]).unwrap();
    assert_eq!(open_session(&addr), before);
    assert!(server.0.id() > 0);
}
