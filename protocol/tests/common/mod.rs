//! Helpers shared by the protocol's integration tests.
#![allow(dead_code)]

use glam::{DVec3, Vec3};
use proptest::prelude::*;

/// The frame with f³ at polar angles (θ, φ) and f¹ at angle ψ from x̂′, evaluated in f64
/// directly from the definition (rotation by θ about â = ẑ × f³), independent of the codec's
/// lookup tables.
pub fn frame_from_angles(theta: f64, phi: f64, psi: f64) -> [Vec3; 3] {
    let f3 = DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    );
    let axis = DVec3::new(-phi.sin(), phi.cos(), 0.0);
    let rotate = |v: DVec3| {
        v * theta.cos() + axis * axis.dot(v) * (1.0 - theta.cos()) + axis.cross(v) * theta.sin()
    };
    let (x, y) = (rotate(DVec3::X), rotate(DVec3::Y));
    let f1 = x * psi.cos() + y * psi.sin();
    [f1.as_vec3(), f3.cross(f1).as_vec3(), f3.as_vec3()]
}

/// Angle between two vectors in radians, accurate also for nearly parallel vectors.
pub fn angle_between(a: Vec3, b: Vec3) -> f32 {
    let (a, b) = (a.as_dvec3(), b.as_dvec3());
    a.cross(b).length().atan2(a.dot(b)) as f32
}

/// Largest deviation of `frame` from an orthonormal right-handed frame.
pub fn frame_defect(frame: &[Vec3; 3]) -> f32 {
    let [a, b, c] = *frame;
    [
        (a.length() - 1.0).abs(),
        (b.length() - 1.0).abs(),
        (c.length() - 1.0).abs(),
        a.dot(b).abs(),
        a.dot(c).abs(),
        b.dot(c).abs(),
        (a.cross(b) - c).length(),
    ]
    .into_iter()
    .fold(0.0, f32::max)
}

/// Where the shared real data lives, or `None` (with a note) when it is absent.
pub fn shared_data() -> Option<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("shared data not found at {}; skipping", dir.display());
        None
    }
}

/// Steps of the float strategies below: 2^24 evenly spaced values per range.
const FLOAT_STEPS: u32 = 1 << 24;

/// A float uniform on [lo, hi], drawn through an integer. proptest's own float range sampler
/// (1.12) can trip its internal assertion `self.low - result < initial.step` for some seeds, so
/// the tests do not use it.
pub fn uniform_f64(lo: f64, hi: f64) -> impl Strategy<Value = f64> + Clone {
    (0..=FLOAT_STEPS).prop_map(move |i| lo + (hi - lo) * (f64::from(i) / f64::from(FLOAT_STEPS)))
}

/// [`uniform_f64`] in f32, clamped so rounding never leaves [lo, hi].
pub fn uniform_f32(lo: f32, hi: f32) -> impl Strategy<Value = f32> + Clone {
    uniform_f64(f64::from(lo), f64::from(hi)).prop_map(move |x| (x as f32).clamp(lo, hi))
}
