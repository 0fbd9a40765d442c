//! Refinement cost per cut node per update (thesis §5.2.3; issue target ≤ 33 ns, i.e. one core
//! serves ≥ 100 clients at 10 updates/s) for a cut of about 30 K nodes under a slowly orbiting
//! camera (0.25° per update, the way an interactive client moves).
//!
//! Models: a synthetic balanced plane of 2^17 − 1 nodes, always; and a real archive when
//! `CAS_REFINE_ARCHIVE=path/to/model.cas` is set (e.g. lion-takanawa as built by
//! `scripts/bandwidth.sh`). Baseline in the same run: the bare per-node view tests (cull +
//! screen size) over the same cut, which any refinement must pay.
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
const VIEWPORT: [u32; 2] = [1024, 1024];
const STEP_RAD: f32 = 0.25 * std::f32::consts::PI / 180.0;
const FOV_Y_RAD: f32 = 0.8;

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

/// Distance (in bounding radii) whose converged cut is closest to [`TARGET_CUT`].
fn calibrate(model: &Arc<ServedModel>, orbit: &Orbit) -> (f32, usize) {
    let mut best = (1.0, 0usize);
    for step in 0..40 {
        let d = 0.4 * 1.12f32.powi(step);
        let (mut m, _) = CutMirror::new(Arc::clone(model));
        let _ = m.apply_view(&orbit.view(1, d, 0.0));
        let len = m.cut_len();
        if len.abs_diff(TARGET_CUT) < best.1.abs_diff(TARGET_CUT) {
            best = (d, len);
        }
    }
    best
}

/// Mean ns per cut node per update over `updates` orbit steps, plus the bare view-test floor.
fn measure(
    model: &Arc<ServedModel>,
    orbit: &Orbit,
    distance: f32,
    updates: u32,
) -> (f64, f64, f64) {
    let (mut mirror, _) = CutMirror::new(Arc::clone(model));
    let _ = mirror.apply_view(&orbit.view(0, distance, 0.0));
    let mut nodes = 0usize;
    let mut ops = 0usize;
    let start = Instant::now();
    for i in 1..=updates {
        nodes += mirror.cut_len();
        let update = mirror.apply_view(&orbit.view(i, distance, i as f32 * STEP_RAD));
        ops += update.map(|u| u.ops.len()).unwrap_or(0);
    }
    let refine_ns = start.elapsed().as_nanos() as f64 / nodes as f64;
    // Floor: the per-node tests alone over the same final cut.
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
    let floor_ns = start.elapsed().as_nanos() as f64 / (indices.len() as f64 * f64::from(updates));
    (refine_ns, floor_ns, ops as f64 / f64::from(updates))
}

fn bench_model(c: &mut Criterion, label: &str, model: Arc<ServedModel>, orbit: Orbit) {
    let (distance, cut) = calibrate(&model, &orbit);
    let (refine_ns, floor_ns, ops) = measure(&model, &orbit, distance, 2000);
    println!(
        "{label}: {} nodes, cut {cut} at {distance:.2} radii, {:?} {}x{}: refine {refine_ns:.1} ns/node/update \
         (view tests alone {floor_ns:.1} ns/node, ratio {:.2}), {ops:.1} ops/update",
        model.node_count(),
        std::env::consts::ARCH,
        VIEWPORT[0],
        VIEWPORT[1],
        refine_ns / floor_ns,
    );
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
