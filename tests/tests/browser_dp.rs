//! The web page on a differential-point model in a real headless Chromium: with WebGPU the
//! DP renderer draws the streamed cut, with WebGL2 the DP software rasteriser does; both
//! converge with no console errors and cover what a native client's DP render of the same
//! view covers (within 10 %).

mod browser_support;

use std::path::PathBuf;
use std::sync::OnceLock;

use browser_support::{DriverSummary, WebServer, browser_env, covered_fraction, load_shot};
use cas_client::render::RenderedImage;
use cas_client::render::dp::{DpRenderSettings, DpSoftwareRenderer};
use cas_server::cli::build_dp::build_dp_archive;
use cas_server::cli::progress::NoProgress;
use cas_server::dp::DpParams;
use cas_web::report::PageReport;

/// The bunny's differential archive, built once per test binary.
fn bunny_dp_archive() -> Option<PathBuf> {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let source = [
        root.join("data/bunny.obj"),
        root.join("../shared/data/meshes/bunny.obj"),
    ]
    .into_iter()
    .find(|p| p.exists())?;
    let dir = DIR.get_or_init(|| tempfile::tempdir().expect("temp dir"));
    let archive = dir.path().join("bunny-dp.cas");
    if !archive.exists() {
        build_dp_archive(&[source], &DpParams::default(), &archive, &NoProgress)
            .expect("build bunny DP archive");
    }
    Some(archive)
}

fn check_run(summary: &DriverSummary, backend: &str, generation: &str) -> PageReport {
    assert!(
        summary.console_errors.is_empty() && summary.page_errors.is_empty(),
        "errors: {:?} {:?}",
        summary.console_errors,
        summary.page_errors
    );
    let r = summary.last().clone();
    assert_eq!(
        (r.backend.as_str(), r.generation.as_str()),
        (backend, generation)
    );
    assert_eq!(r.model, "bunny-dp");
    assert!(r.converged, "{r:#?}");
    assert!(r.nodes_in_cut > 1000, "cut of {} DPs", r.nodes_in_cut);
    assert!(r.frames_drawn >= 1 && r.points_drawn > 0, "{r:#?}");
    // 14–15 bytes per DP record, colour groups and op framing on top.
    assert!(r.payload_bytes as usize >= r.nodes_in_cut * 14, "{r:#?}");
    r
}

/// A native client's DP render of the page's final view, over the page's background.
fn native_render(server: &WebServer, page: &PageReport) -> RenderedImage {
    let camera = page.camera.expect("the page reports its camera");
    let client = server.native_client_at("bunny-dp", page, "browser-dp-test");
    let session = client.session().expect("session");
    assert_eq!(session.cut_len(), page.nodes_in_cut, "same view, same cut");
    let (dps, colors) = session.cut_dp_arrays();
    let mut software = DpSoftwareRenderer::new(4);
    software.set_dps(&dps, colors.as_deref()).expect("set");
    let (mut image, _) = software.render(&camera, page.viewport_px, &DpRenderSettings::default());
    browser_support::over_page_background(&mut image);
    image
}

#[test]
fn webgpu_and_webgl2_pages_draw_differential_points() {
    let (Some(env), Some(archive)) = (browser_env(), bunny_dp_archive()) else {
        return;
    };
    let _one = browser_support::one_browser();
    let server = WebServer::start(&archive, &env.dist);
    // SwiftShader's WebGPU is a software adapter, where the page draws on the CPU unless
    // asked (`gpu=1`).
    let runs = [
        ("webgpu", "&gpu=1", "WebGPU", "gpu"),
        ("webgl", "", "WebGL2", "cpu"),
    ];
    for (gpu, query, backend, generation) in runs {
        let shot = browser_support::shot_path(&format!("bunny-dp-{gpu}.png"));
        let summary = browser_support::run_driver(
            &env,
            &server.page_url(&format!("?model=bunny-dp{query}")),
            gpu,
            "load",
            Some(&shot),
            |_, _| {},
        );
        let r = check_run(&summary, backend, generation);
        let page = load_shot(&shot);
        let native = native_render(&server, &r);
        let (p, n) = (covered_fraction(&page), covered_fraction(&native));
        println!(
            "{backend} page: {} DPs, {} payload bytes, coverage {p:.4} vs native {n:.4}",
            r.nodes_in_cut, r.payload_bytes
        );
        assert!(n > 0.01, "the native render is empty");
        assert!((p - n).abs() <= 0.10 * n, "page {p:.4} vs native {n:.4}");
    }
}
