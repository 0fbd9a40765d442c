//! Refinement cost per cut node per update (thesis §5.2.3; issue target ≤ 33 ns, i.e. one core
//! serves ≥ 100 clients at 10 updates/s) for a cut of about 30 K nodes under an orbiting camera:
//! 0.25° per update (the way an interactive client moves) and 3° (the load test's orbit), each
//! with the coherent pass the server runs (nodes a camera step cannot change are skipped) and
//! with the full pass that tests every node.
//!
//! Models: a synthetic balanced plane of 2^17 − 1 nodes, always; and a real archive when
//! `CAS_REFINE_ARCHIVE=path/to/model.cas` is set (e.g. lion-takanawa as built by
//! `scripts/bandwidth.sh`). Baseline in the same run: the bare per-node view tests (cull +
//! screen size) over the same cut, which any refinement must pay.
//!
//! `CAS_REFINE_CUT=N` aims the camera at a cut of about N nodes instead (a large archive such
//! as autzen-full converges to ~400 K at the load test's distance), and
//! `CAS_REFINE_UPDATES=N` sets the updates per measured run (500).
//!
//! `cargo bench -p cas-server --bench refine`

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use cas_protocol::msg::{Camera, View, ViewMode};
use cas_protocol::view::ViewGeometry;
use cas_server::archive::Archive;
use cas_server::cut::synthetic::plane_model;
use cas_server::cut::{CutMirror, ServedModel};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;

const TARGET_CUT: usize = 30_000;
const UPDATES: u32 = 500;
const VIEWPORT: [u32; 2] = [1024, 1024];
const STEP_RAD: f32 = 0.25 * std::f32::consts::PI / 180.0;
const FAST_STEP_RAD: f32 = 3.0 * std::f32::consts::PI / 180.0;
const FOV_Y_RAD: f32 = 0.8;

/// A positive integer from the environment, or `default`.
fn env_count(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(default)
}

/// Orbit camera around the model centre, `up` the model's up axis.
struct Orbit {
    center: Vec3,
    radius: f32,
    up: Vec3,
    elevation: f32,
}

impl Orbit {
    fn of(model: &ServedModel, up: Vec3, elevation: f32) -> Self {
        let q = model.codec().quant;
        let (lo, hi) = (Vec3::from(q.bbox_min), Vec3::from(q.bbox_max));
        Orbit {
            center: 0.5 * (lo + hi),
            radius: 0.5 * (hi - lo).length(),
            up,
            elevation,
        }
    }

    fn view(&self, seq: u32, distance_radii: f32, angle: f32) -> View {
        let side = self.up.any_orthonormal_vector();
        let other = self.up.cross(side);
        let horizontal = side * angle.cos() + other * angle.sin();
        let dir = horizontal * self.elevation.cos() + self.up * self.elevation.sin();
        let d = distance_radii * self.radius;
        let camera = Camera {
            eye: (self.center + dir * d).into(),
            target: self.center.into(),
            up: self.up.into(),
            fov_y_rad: FOV_Y_RAD,
            near: 1e-3 * self.radius,
            far: (distance_radii + 2.0) * self.radius,
        };
        View {
            seq,
            camera,
            viewport_px: VIEWPORT,
            mode: ViewMode::ViewDependent,
            budget_bytes: None,
        }
    }
}

/// Distance (in bounding radii) whose converged cut is closest to [`TARGET_CUT`] (or
/// `CAS_REFINE_CUT`).
fn calibrate(model: &Arc<ServedModel>, orbit: &Orbit) -> (f32, usize) {
    let target = env_count("CAS_REFINE_CUT", TARGET_CUT);
    let mut best = (1.0, 0usize);
    for step in 0..40 {
        let d = 0.4 * 1.12f32.powi(step);
        let (mut m, _) = CutMirror::new(Arc::clone(model));
        let _ = m.apply_view(&orbit.view(1, d, 0.0));
        let len = m.cut_len();
        if len.abs_diff(target) < best.1.abs_diff(target) {
            best = (d, len);
        }
    }
    best
}

/// One measured run: mean ns per cut node per update, the share of cut nodes tested, ops per
/// update.
struct Run {
    ns_per_node: f64,
    tested: f64,
    ops: f64,
}

/// `updates` orbit steps of `step` radians from a converged cut.
fn measure(
    model: &Arc<ServedModel>,
    orbit: &Orbit,
    distance: f32,
    step: f32,
    full_pass: bool,
    updates: u32,
) -> Run {
    let (mut mirror, _) = CutMirror::new(Arc::clone(model));
    mirror.set_full_pass(full_pass);
    let _ = mirror.apply_view(&orbit.view(0, distance, 0.0));
    let (mut nodes, mut tested, mut ops) = (0usize, 0usize, 0usize);
    let start = Instant::now();
    for i in 1..=updates {
        nodes += mirror.cut_len();
        let update = mirror.apply_view(&orbit.view(i, distance, i as f32 * step));
        ops += update.map(|u| u.ops.len()).unwrap_or(0);
        tested += mirror.last_tested();
    }
    Run {
        ns_per_node: start.elapsed().as_nanos() as f64 / nodes as f64,
        tested: tested as f64 / nodes as f64,
        ops: ops as f64 / f64::from(updates),
    }
}

/// The bare per-node view tests (cull + screen size) over the converged cut, ns per node: what
/// a pass that tests every node pays at least.
fn view_test_floor(model: &Arc<ServedModel>, orbit: &Orbit, distance: f32, updates: u32) -> f64 {
    let (mut mirror, _) = CutMirror::new(Arc::clone(model));
    let _ = mirror.apply_view(&orbit.view(0, distance, 0.0));
    let indices: Vec<u32> = mirror.cut_indices().collect();
    let start = Instant::now();
    let mut visible = 0usize;
    for i in 1..=updates {
        let v = orbit.view(i, distance, i as f32 * STEP_RAD);
        let g = ViewGeometry::new(&v.camera, v.viewport_px);
        for &index in &indices {
            let b = model.bounds(index);
            visible += usize::from(g.refinement(b).is_mergeable());
        }
    }
    black_box(visible);
    start.elapsed().as_nanos() as f64 / (indices.len() as f64 * f64::from(updates))
}

fn bench_model(c: &mut Criterion, label: &str, model: Arc<ServedModel>, orbit: Orbit) {
    let (distance, cut) = calibrate(&model, &orbit);
    println!(
        "{label}: {} nodes, cut {cut} at {distance:.2} radii, {} {}x{}, view tests alone {:.1} ns/node",
        model.node_count(),
        std::env::consts::ARCH,
        VIEWPORT[0],
        VIEWPORT[1],
        view_test_floor(&model, &orbit, distance, 1000),
    );
    let updates =
        u32::try_from(env_count("CAS_REFINE_UPDATES", UPDATES as usize)).unwrap_or(UPDATES);
    // The machine is shared: each figure is the best of five runs.
    for (step, name) in [(STEP_RAD, "0.25°"), (FAST_STEP_RAD, "3°")] {
        for (full, pass) in [(false, "coherent"), (true, "full")] {
            let r = (0..5)
                .map(|_| measure(&model, &orbit, distance, step, full, updates))
                .min_by(|a, b| a.ns_per_node.total_cmp(&b.ns_per_node))
                .unwrap_or(Run {
                    ns_per_node: f64::NAN,
                    tested: f64::NAN,
                    ops: f64::NAN,
                });
            println!(
                "  {name}/update, {pass} pass: {:.1} ns/node/update, {:.1} % of the cut tested, \
                 {:.1} ops/update",
                r.ns_per_node,
                100.0 * r.tested,
                r.ops
            );
        }
    }
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    let _ = mirror.apply_view(&orbit.view(0, distance, 0.0));
    let mut group = c.benchmark_group("refine");
    group.throughput(Throughput::Elements(mirror.cut_len() as u64));
    let mut i = 0u32;
    group.bench_function(label, |b| {
        b.iter(|| {
            i += 1;
            black_box(
                mirror
                    .apply_view(&orbit.view(i, distance, i as f32 * STEP_RAD))
                    .ok(),
            );
        })
    });
    group.finish();
}

fn refine(c: &mut Criterion) {
    match plane_model("plane", 16, 16) {
        Ok(model) => {
            let orbit = Orbit::of(&model, Vec3::Z, 0.6);
            bench_model(c, "synthetic plane 2^17", Arc::new(model), orbit);
        }
        Err(e) => println!("synthetic plane: {e}"),
    }
    if let Ok(path) = std::env::var("CAS_REFINE_ARCHIVE") {
        let path = Path::new(&path);
        let up = if std::env::var("CAS_REFINE_UP").as_deref() == Ok("y") {
            Vec3::Y
        } else {
            Vec3::Z
        };
        let loaded = Archive::open(path)
            .map_err(|e| e.to_string())
            .and_then(|a| ServedModel::from_archive("archive", &a).map_err(|e| e.to_string()));
        match loaded {
            Ok(model) => {
                let orbit = Orbit::of(&model, up, 0.3);
                let label = path
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or("archive")
                    .to_owned();
                bench_model(c, &label, Arc::new(model), orbit);
            }
            Err(e) => println!("{}: {e}", path.display()),
        }
    } else {
        println!("CAS_REFINE_ARCHIVE not set: real-archive case skipped");
    }
}

criterion_group!(benches, refine);
criterion_main!(benches);
