//! The viewer window under Xvfb: `cas-desktop view` opens, connects to an in-process server
//! over WebSocket (`ws://…/ws`; the blocking render tests cover raw TCP) or builds and serves
//! a local file itself, streams the bunny, and both its own screenshot and an X screenshot of
//! the root window show the model (not a blank view). Needs Xvfb, ImageMagick's `import` and the built
//! `cas-desktop` binary next to this test's target directory (`cargo build -p cas-desktop`);
//! without them it says so and returns.

mod render_common;

use std::process::{Command, Stdio};
use std::time::Duration;

use render_common::*;

/// Skips with a note, or fails when `CAS_WINDOW_REQUIRED=1` (CI) says the window test must run.
fn skip(why: &str) {
    if std::env::var("CAS_WINDOW_REQUIRED").is_ok_and(|v| v == "1") {
        panic!("window test cannot run: {why} (CAS_WINDOW_REQUIRED=1)");
    }
    println!("{why}; skipping the window test");
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Pixels that differ from the most common colour (the background).
fn non_background_pixels(path: &std::path::Path) -> usize {
    let img = image::open(path).expect("open screenshot").to_rgba8();
    let mut counts = std::collections::HashMap::new();
    for p in img.pixels() {
        *counts.entry(p.0).or_insert(0usize) += 1;
    }
    let background = counts
        .iter()
        .max_by_key(|(_, n)| **n)
        .map(|(c, _)| *c)
        .unwrap_or([0; 4]);
    img.pixels().filter(|p| p.0 != background).count()
}

#[test]
fn viewer_window_connects_and_shows_the_model() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start("bunny", &source);
    viewer_shows(&server, "bunny", 0);
}

/// The same window on a differential-point model: the DP renderer draws the streamed cut.
#[test]
fn viewer_window_shows_a_differential_model() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let server = RenderServer::start_differential("bunny-dp", &source);
    viewer_shows(&server, "bunny-dp", 1);
}

/// `cas-desktop view FILE` on a mesh: the window opens at once, the file is built into a
/// fresh cache folder and served in process, and the view shows the model.
#[test]
fn viewer_window_opens_a_local_mesh() {
    let Some(source) = data_or_shared("bunny.obj", "meshes/bunny.obj") else {
        return;
    };
    let cache = tempfile::tempdir().expect("tempdir");
    let args = [source.as_os_str().to_owned()];
    let cached = viewer_window_shows(&args, &[("XDG_CACHE_HOME", cache.path())], 2, 60);
    if cached {
        let built = std::fs::read_dir(cache.path().join("cas-viewer"))
            .expect("cache folder")
            .count();
        assert_eq!(built, 1, "one cached archive");
    }
}

/// Runs the viewer under its own Xvfb display on `model` and checks both screenshots.
fn viewer_shows(server: &RenderServer, model: &str, display_offset: u32) {
    let args = ["--server", &server.ws_url(), "--model", model].map(std::ffi::OsString::from);
    viewer_window_shows(&args, &[], display_offset, 15);
}

/// Runs `cas-desktop view ARGS` under its own Xvfb display for `exit_after_s`, grabs the
/// root window 5 s before the end, and checks both screenshots; `false` if it was skipped.
fn viewer_window_shows(
    args: &[std::ffi::OsString],
    envs: &[(&str, &std::path::Path)],
    display_offset: u32,
    exit_after_s: u64,
) -> bool {
    let Some(bin) = desktop_binary() else {
        skip("the cas-desktop binary is not built");
        return false;
    };
    if !have("Xvfb") || !have("import") {
        skip("Xvfb or ImageMagick import is missing");
        return false;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let display = format!(":{}", 90 + 3 * (std::process::id() % 9) + display_offset);
    let mut xvfb = Command::new("Xvfb")
        .args([
            display.as_str(),
            "-screen",
            "0",
            "1024x768x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    std::thread::sleep(Duration::from_secs(2));
    let own = dir.path().join("own.png");
    let mut viewer = Command::new(&bin);
    viewer
        .arg("view")
        .args(args)
        .args(["--exit-after-s", &exit_after_s.to_string(), "--screenshot"])
        .arg(&own)
        .env("DISPLAY", &display)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    for (key, value) in envs {
        viewer.env(key, value);
    }
    let mut viewer = viewer.spawn().expect("start viewer");
    std::thread::sleep(Duration::from_secs(exit_after_s - 5));
    let root = dir.path().join("root.png");
    let grabbed = Command::new("import")
        .args(["-display", &display, "-window", "root"])
        .arg(&root)
        .status();
    let status = viewer.wait().expect("viewer exit");
    let _ = xvfb.kill();
    let _ = xvfb.wait();
    assert!(status.success(), "viewer exited with {status}");
    assert!(grabbed.is_ok_and(|s| s.success()), "import failed");
    let own_px = non_background_pixels(&own);
    let root_px = non_background_pixels(&root);
    println!(
        "viewer screenshot: {own_px} model pixels; X root screenshot: {root_px} non-background pixels"
    );
    // The bunny fills a good part of the view, and the panels add text on top.
    assert!(
        own_px > 5_000,
        "viewer's own screenshot is blank ({own_px} px)"
    );
    assert!(root_px > 20_000, "X screenshot is blank ({root_px} px)");
    true
}
