//! A converged statistical-point close-up is hole-free: on the real bunny, armadillo, Venus and
//! horse, at 1.5 and 3 bounding radii and at 512², 1024² and 1920×1080, at most 0.1 % of the
//! pixels the input mesh covers are left at background, in the software renderer and (where an
//! adapter exists, lavapipe in CI) the GPU compute path and CPU generation. Vertex pulling
//! draws at most Table 3.1's 54 points per node (larger ones past that, pull.wgsl) and is held to
//! [`MAX_PULL_HOLES`].
//! Laurana misses that target (0.10 % at 3 radii, along the relief of its base) and is held to
//! 0.3 % so that it cannot get worse unnoticed.
//! Drawn as the thesis did (Table 3.1's 4 px count at 1.8 px for every larger node) the same
//! close-up leaves more than half the surface as holes, so the check can fail.
//!
//! Skipped with a note when `../shared/data` is absent.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use cas_bench::fidelity::{Reference, compare};
use cas_bench::ours::OursModel;
use cas_bench::sweep::camera_at;
use cas_client::render::headless::HeadlessGpu;
use cas_client::render::settings::Generation;
use cas_client::render::sync::sync_store;
use cas_client::render::{RenderSettings, RenderedImage};

/// The bound: reference-covered pixels left at background.
const MAX_HOLES: f64 = 0.001;
/// Vertex pulling's enlarged points for nodes past 54 points (measured up to 0.42 %).
const MAX_PULL_HOLES: f64 = 0.005;
/// The thesis' rule leaves at least this much at 1.5 radii (measured 57–80 %).
const MIN_TABLE_HOLES: f64 = 0.005;

const SIZES: [[u32; 2]; 3] = [[512, 512], [1024, 1024], [1920, 1080]];
const DISTANCES_RADII: [f32; 2] = [1.5, 3.0];

fn data() -> Option<PathBuf> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if data.join("meshes").exists() {
        Some(data)
    } else {
        println!("{} not found; skipping", data.display());
        None
    }
}

fn holes(image: &RenderedImage, reference: &RenderedImage) -> f64 {
    compare(image, reference).unwrap().hole_fraction
}

fn check(mesh: &str) {
    check_within(mesh, MAX_HOLES);
}

fn check_within(mesh: &str, max_holes: f64) {
    let Some(data) = data() else { return };
    let input = data.join("meshes").join(mesh);
    let dir = tempfile::tempdir().unwrap();
    let archive = cas_bench::ours::archive(dir.path(), "model", &input).unwrap();
    let model = OursModel::open(&archive).unwrap();
    let reference = Reference::open(&input).unwrap();
    let mut gpu = match HeadlessGpu::new() {
        Ok(g) => Some(g),
        Err(e) => {
            println!("no GPU adapter ({e}); software path only");
            None
        }
    };
    let settings = RenderSettings::default();
    let table = RenderSettings {
        grow_magnified_points: false,
        ..settings
    };
    let mut software = cas_client::render::SoftwareRenderer::new();
    for size in SIZES {
        for d in DISTANCES_RADII {
            let camera = camera_at(model.info(), d);
            let (mut stream, _) = model.open_stream().unwrap();
            stream.view(camera, size).unwrap();
            let want = reference.render(&camera, size);
            sync_store(software.nodes(), stream.session());
            let at = format!("{mesh} at {d} radii, {}x{}", size[0], size[1]);
            let soft = holes(&software.render(&camera, size, &settings).0, &want);
            println!("{at}: software holes {soft:.5}");
            assert!(
                soft <= max_holes,
                "{at}: software leaves {soft:.5} as holes"
            );
            if d == DISTANCES_RADII[0] {
                let thesis = holes(&software.render(&camera, size, &table).0, &want);
                println!("{at}: software holes with Table 3.1 points {thesis:.5}");
                assert!(
                    thesis >= MIN_TABLE_HOLES,
                    "{at}: the close-up is not magnified enough to test ({thesis:.5})"
                );
            }
            let Some(gpu) = gpu.as_mut() else { continue };
            sync_store(gpu.renderer.nodes(), stream.session());
            for generation in [Generation::Gpu, Generation::Cpu, Generation::VertexPulling] {
                let s = RenderSettings {
                    generation,
                    ..settings
                };
                let (image, stats) = gpu.render_image(&camera, size, &s).unwrap();
                let h = holes(&image, &want);
                println!("{at}: {generation:?} holes {h:.5} ({stats:?})");
                let bound = if generation == Generation::VertexPulling {
                    MAX_PULL_HOLES.max(max_holes)
                } else {
                    max_holes
                };
                assert!(h <= bound, "{at}: {generation:?} leaves {h:.5} as holes");
            }
        }
    }
}

#[test]
fn bunny_close_ups_are_hole_free() {
    check("bunny.obj");
}

#[test]
fn armadillo_close_ups_are_hole_free() {
    check("armadillo.obj");
}

#[test]
fn venus_close_ups_are_hole_free() {
    check("venus.off");
}

#[test]
fn horse_close_ups_are_hole_free() {
    check("horse.ply");
}

#[test]
fn laurana_close_ups_stay_within_their_measured_holes() {
    check_within("laurana.ply", 0.003);
}
