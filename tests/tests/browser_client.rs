//! The web client in a real headless Chromium against a live server on loopback: WebGPU with
//! the guide's flags (SwiftShader, a software adapter: GPU generation asked for by `gpu=1`,
//! the page's default there is the CPU path), WebGL2 (CPU generation) without them, a message on a browser with
//! neither, a scripted orbit compared frame by frame with a native client following the same
//! cameras, the screenshot's coverage against the desktop renderer's image of the same view
//! and its holes against the input mesh,
//! and a server killed mid-session that the page survives by Resume, without any node being
//! sent again.

mod browser_support;

use std::time::Duration;

use browser_support::{
    BrowserEnv, DriverSummary, WebServer, browser_env, bunny_archive, covered_fraction, load_shot,
};
use cas_client::app::stream::StreamClient;
use cas_client::camera_path::{CameraPath, ModelFrame};
use cas_client::render::headless::{Backend, HeadlessRenderer};
use cas_client::render::sync::sync_store;
use cas_client::render::{RenderSettings, RenderedImage};
use cas_web::report::PageReport;

/// Checks every page run shares: it finished, drew, streamed, and logged no error.
fn check_clean_run(summary: &DriverSummary, backend: &str, generation: &str) -> PageReport {
    let r = summary.last().clone();
    assert!(
        summary.console_errors.is_empty(),
        "console errors: {:?}",
        summary.console_errors
    );
    assert!(
        summary.page_errors.is_empty(),
        "page errors: {:?}",
        summary.page_errors
    );
    assert_eq!(r.backend, backend, "{r:#?}");
    assert_eq!(r.generation, generation, "{r:#?}");
    assert_eq!(r.model, "bunny");
    assert!(r.converged, "{r:#?}");
    assert!(r.nodes_in_cut > 100, "cut of {} nodes", r.nodes_in_cut);
    assert!(r.frames_drawn >= 1, "{r:#?}");
    // The GPU's counters come back a frame or more late: read them from the end of the run.
    let points = summary
        .stats
        .as_ref()
        .map_or(r.points_drawn, |s| s.points_drawn);
    assert!(points > 0, "no points drawn: {r:#?}");
    assert!(r.payload_bytes as usize >= r.nodes_in_cut * 13, "{r:#?}");
    // The page asks for packed Updates and decodes them: fewer bytes crossed the socket than
    // the node records it applied. Shadow values come in messages of their own, beside the
    // Updates, so a shadowed run is not held to this (the runs without shadows are).
    if r.shadow_values == 0 {
        assert!(r.bytes_received < r.payload_bytes, "{r:#?}");
    }
    assert!(r.first_image_ms.is_some() && r.converged_ms.is_some());
    r
}

/// The desktop renderer's image of the page's final view (GPU where an adapter exists, the
/// software rasteriser otherwise) composited over the page's background, and what drew it.
fn desktop_render(server: &WebServer, page: &PageReport) -> (RenderedImage, String) {
    let camera = page.camera.expect("the page reports its camera");
    let client = server.native_client_at("bunny", page, "browser-test");
    let mut renderer = HeadlessRenderer::new(Backend::Gpu)
        .or_else(|e| {
            println!("no GPU adapter for the desktop render ({e}); using the software rasteriser");
            HeadlessRenderer::new(Backend::Software)
        })
        .expect("a renderer");
    let synced = sync_store(renderer.nodes(), client.session().expect("session"));
    assert!(synced.failed.is_empty());
    let (mut image, _) = renderer
        .render_image(&camera, page.viewport_px, &RenderSettings::default())
        .expect("render");
    browser_support::over_page_background(&mut image);
    (image, renderer.describe())
}

/// The screenshot's covered fraction is within 10 % of the desktop image's.
fn check_coverage(server: &WebServer, page: &PageReport, shot: &std::path::Path) {
    let page_img = load_shot(shot);
    let (desktop, what) = desktop_render(server, page);
    let (p, d) = (covered_fraction(&page_img), covered_fraction(&desktop));
    println!(
        "coverage: page {p:.4} ({}x{}), desktop {d:.4} ({}x{}, {what})",
        page_img.width, page_img.height, desktop.width, desktop.height
    );
    assert!(d > 0.01, "the desktop render is empty");
    assert!(
        (p - d).abs() <= 0.10 * d,
        "page coverage {p:.4} vs desktop {d:.4}"
    );
}

/// The page's screenshot against the input mesh drawn for the page's camera: at most 0.1 % of
/// the pixels the mesh covers show the page's background (the hole bound of the desktop paths,
/// `bench/tests/hole_free.rs`, on the browser's WebGPU and WebGL2 paths).
fn check_holes(page: &PageReport, shot: &std::path::Path) {
    let Some(mesh) = browser_support::bunny_mesh() else {
        return;
    };
    let camera = page.camera.expect("the page reports its camera");
    let page_img = load_shot(shot);
    assert_eq!(
        [page_img.width, page_img.height],
        page.viewport_px,
        "screenshot and viewport differ"
    );
    let reference = cas_bench::fidelity::Reference::open(&mesh)
        .expect("reference mesh")
        .render(&camera, page.viewport_px);
    // The screenshot has no alpha: the page's background colour marks what it left empty.
    let mut page_img = page_img;
    let bg = cas_web::report::VIEW_BACKGROUND_RGB;
    for p in page_img.rgba.chunks_exact_mut(4) {
        p[3] = if cas_web::report::covered_pixels(p, bg) == 0 {
            0
        } else {
            255
        };
    }
    let covered = reference.covered_pixels();
    let fraction = cas_bench::fidelity::compare(&page_img, &reference)
        .expect("same size")
        .hole_fraction;
    println!("holes against the mesh: {fraction:.5} of {covered} px");
    assert!(covered > 1_000, "the reference covers {covered} px only");
    assert!(
        fraction <= 0.001,
        "the page leaves {fraction:.5} of the surface as holes"
    );
}

fn setup() -> Option<(BrowserEnv, std::path::PathBuf)> {
    let env = browser_env()?;
    let archive = bunny_archive()?;
    Some((env, archive))
}

#[test]
fn webgpu_page_streams_renders_and_covers_what_the_desktop_does() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    let shot = browser_support::shot_path("bunny-webgpu.png");
    let summary = browser_support::run_driver(
        &env,
        &server.page_url("?model=bunny&gpu=1"),
        "webgpu",
        "load",
        Some(&shot),
        |_, _| {},
    );
    let r = check_clean_run(&summary, "WebGPU", "gpu");
    println!("webgpu page: {}", r.line("RESULT"));
    check_coverage(&server, &r, &shot);
    check_holes(&r, &shot);
}

#[test]
fn webgl2_page_falls_back_to_cpu_generation() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    let shot = browser_support::shot_path("bunny-webgl2.png");
    let summary = browser_support::run_driver(
        &env,
        &server.page_url("?model=bunny"),
        "webgl",
        "load",
        Some(&shot),
        |_, _| {},
    );
    let r = check_clean_run(&summary, "WebGL2", "cpu");
    println!("webgl2 page: {}", r.line("RESULT"));
    check_coverage(&server, &r, &shot);
    check_holes(&r, &shot);
}

/// A server that needs tokens: the page sends the one in its address fragment (never in the
/// query, so no server or log sees it) in Hello, and streams.
#[test]
fn a_page_with_a_token_in_its_fragment_streams_from_a_server_that_needs_one() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let secret = [5u8; 32];
    let key = cas_server::net::token::TokenKey::from_bytes(&secret).expect("key");
    let token = key.mint(
        "bunny",
        std::time::SystemTime::now() + std::time::Duration::from_secs(600),
    );
    let server = WebServer::start_with_tokens(&archive, &env.dist, key);
    let url = server.page_url(&format!("?model=bunny#token={token}"));
    let summary = browser_support::run_driver(&env, &url, "webgl", "load", None, |_, _| {});
    check_clean_run(&summary, "WebGL2", "cpu");
    assert_eq!(server.metric("cas_errors_total{code=\"unauthorized\"}"), 0);
}

/// `?sun=`: the page asks the server for shadows and shades with them (thesis ch. 7).
#[test]
fn the_page_shades_with_the_shadows_the_server_streams() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    let shot = browser_support::shot_path("bunny-shadows-webgl2.png");
    let summary = browser_support::run_driver(
        &env,
        &server.page_url("?model=bunny&sun=0.4%2C1%2C0.3"),
        "webgl",
        "load",
        Some(&shot),
        |_, _| {},
    );
    let r = check_clean_run(&summary, "WebGL2", "cpu");
    println!("shadowed page: {}", r.line("RESULT"));
    assert!(
        r.shadow_values as usize >= r.nodes_in_cut,
        "{} visibility values for a cut of {}",
        r.shadow_values,
        r.nodes_in_cut
    );
    assert!(r.shadows_complete, "{r:#?}");
    check_coverage(&server, &r, &shot);
}

/// Each scripted frame is settled before the next, so the server refines the same cut with the
/// same Views as for a native client following the same cameras: the cut and the bytes of node
/// records must match at every frame.
#[test]
fn scripted_orbit_matches_a_native_client_frame_by_frame() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    let spec = "orbit:2.5,10";
    let query = format!("?model=bunny&path={}", spec.replace(',', "%2C"));
    let summary = browser_support::run_driver(
        &env,
        &server.page_url(&query),
        "webgpu",
        "load",
        None,
        |_, _| {},
    );
    // SwiftShader is a software adapter: by default the page generates on the CPU there.
    let last = check_clean_run(&summary, "WebGPU", "cpu");
    let path = CameraPath::parse(spec).expect("path");
    assert_eq!(
        summary.steps.len() as u32,
        path.frames - 1,
        "one STEP per frame but the last"
    );
    assert_eq!(last.path_frame, path.frames - 1);

    let mut native = StreamClient::connect(&server.tcp_url(), "browser-test").expect("connect");
    let info = native.open("bunny").expect("open").clone();
    let frame = ModelFrame::of(&info);
    let page_frames = summary.steps.iter().chain([&last]);
    let mut grew = 0;
    let mut previous_bytes = 0;
    for (i, page) in page_frames.enumerate() {
        // The page's own camera (libm's sin/cos on wasm may differ from the host's in the
        // last bit), checked against the path's.
        let camera = page.camera.expect("the page reports its camera");
        let expected = path.camera(i as u32, &frame);
        let close =
            |a: [f32; 3], b: [f32; 3]| (0..3).all(|k| (a[k] - b[k]).abs() <= 1e-5 * frame.radius);
        assert!(
            close(camera.eye, expected.eye),
            "frame {i}: {camera:?} vs {expected:?}"
        );
        native
            .converge(&camera, page.viewport_px, None, Duration::from_secs(120))
            .expect("converge");
        let cut = native.session().expect("session").cut_len();
        println!(
            "frame {i}: page cut {} / {} B records / {} B received; native cut {cut} / {} B",
            page.nodes_in_cut, page.payload_bytes, page.bytes_received, native.stats.payload_bytes
        );
        assert_eq!(page.nodes_in_cut, cut, "frame {i}: cut sizes differ");
        assert_eq!(
            page.payload_bytes, native.stats.payload_bytes,
            "frame {i}: record bytes"
        );
        assert!(
            page.bytes_received >= previous_bytes,
            "bytes received never shrink"
        );
        grew += usize::from(page.bytes_received > previous_bytes);
        previous_bytes = page.bytes_received;
    }
    assert!(
        grew >= path.frames as usize / 2,
        "new views of the orbit bring new nodes"
    );
}

#[test]
fn a_browser_without_webgpu_or_webgl2_gets_a_message() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    let url = server.page_url("?model=bunny");
    let summary = browser_support::run_driver(&env, &url, "none", "no-graphics", None, |_, _| {});
    assert!(summary.failure.is_none(), "{:?}", summary.failure);
    assert_eq!(summary.statuses, vec!["no-graphics".to_owned()]);
    let message = summary.message.unwrap_or_default();
    assert!(
        message.contains("WebGPU or WebGL2"),
        "page message: {message:?}"
    );
    assert!(summary.results.is_empty());
    assert!(summary.page_errors.is_empty(), "{:?}", summary.page_errors);
}

#[test]
fn killed_server_shows_reconnecting_and_resumes_without_resending_nodes() {
    let Some((env, archive)) = setup() else {
        return;
    };
    let _one = browser_support::one_browser();
    let mut server = WebServer::start(&archive, &env.dist);
    let first_sent = std::cell::Cell::new(0);
    let summary = browser_support::run_driver(
        &env,
        &server.page_url("?model=bunny"),
        "webgl",
        "reconnect",
        None,
        |event, _| match event {
            "converged" => {
                first_sent.set(server.metric("cas_bytes_sent_total"));
                server.kill();
            }
            "reconnecting" => server.restart(&archive, &env.dist),
            _ => {}
        },
    );
    let first = summary
        .results
        .first()
        .expect("a RESULT before the kill")
        .clone();
    let resumed = summary.resumed.clone().expect("a RESULT after the resume");
    summary.last();
    assert!(
        summary
            .statuses
            .iter()
            .any(|s| s.starts_with("reconnecting")),
        "the page showed {:?}",
        summary.statuses
    );
    assert_eq!(
        summary.statuses.last().map(String::as_str),
        Some("streaming")
    );
    assert_eq!(resumed.resumes, 1, "{resumed:#?}");
    assert_eq!(resumed.resent_payload_bytes, 0, "{resumed:#?}");
    assert!(resumed.connections >= 2);
    assert_eq!(
        resumed.nodes_in_cut, first.nodes_in_cut,
        "same camera, same cut"
    );
    assert_eq!(
        resumed.payload_bytes, first.payload_bytes,
        "no node record was sent again"
    );
    // The new connection carried the startup phase (ModelInfo with codebooks) and empty
    // Updates, not the cut. Updates travel packed, so the first connection's bytes cannot be
    // split into startup and records; the cut it carried is most of them, and a resume that
    // re-sent it would cost about as much again.
    assert!(
        resumed.connection_bytes_received * 5 < first.bytes_received,
        "resume cost {} B, the first connection {} B",
        resumed.connection_bytes_received,
        first.bytes_received
    );
    let resent = server.metric("cas_bytes_sent_total");
    println!(
        "first server sent {} B; after the restart {resent} B; page link {} B",
        first_sent.get(),
        resumed.connection_bytes_received
    );
    assert!(resent <= resumed.connection_bytes_received + 1024);
    assert!(
        summary
            .console_errors
            .iter()
            .all(|e| e.contains("WebSocket")),
        "{:?}",
        summary.console_errors
    );
}
