//! Curvature of the DP builder against exact values: Rusinkiewicz's estimate on analytic
//! meshes at several resolutions (the error must stay under a bound proportional to the edge
//! length h, so it shrinks with resolution), and the fundamental-form curvature of Bezier
//! patches against finite differences of the surface and of its normal.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns fail loudly by design

mod dp_common;

use cas_server::dp::bezier::{BezierPatch, PatchJet, principal_of_jet};
use cas_server::dp::frame::Principal;
use cas_server::dp::mesh_curvature::mesh_curvature;
use dp_common::*;
use glam::DVec3;

/// Errors of one mesh against exact curvatures: (max |Δλ_u|, max |Δλ_v|) over the vertices
/// `check` selects, and the mean edge length h.
fn curvature_errors(
    positions: &[DVec3],
    faces: Vec<[u32; 3]>,
    check: impl Fn(usize, &Principal) -> Option<(f64, f64)>,
) -> (f64, f64, f64) {
    let mesh = cloud(positions, faces.clone());
    let curv = mesh_curvature(&mesh.positions, &faces, 1e-9).unwrap();
    let (mut max_u, mut max_v, mut checked) = (0.0f64, 0.0f64, 0usize);
    for (v, principal) in curv.principal.iter().enumerate() {
        let principal = principal.expect("every vertex of an analytic mesh has curvature");
        if let Some((du, dv)) = check(v, &principal) {
            max_u = max_u.max(du);
            max_v = max_v.max(dv);
            checked += 1;
        }
    }
    assert!(checked > 0);
    let h = faces
        .iter()
        .map(|f| (positions[f[0] as usize] - positions[f[1] as usize]).length())
        .sum::<f64>()
        / faces.len() as f64;
    (max_u, max_v, h)
}

/// Asserts err ≤ c·h^order at every resolution and that the finest beats the coarsest.
fn assert_shrinks(name: &str, results: &[(f64, f64, f64)], c: f64, order: i32) {
    for &(eu, ev, h) in results {
        let bound = c * h.powi(order);
        println!(
            "{name}: h = {h:.4}  max |Δλ_u| = {eu:.5}  max |Δλ_v| = {ev:.5}  bound {c}·h^{order} = {bound:.5}"
        );
        assert!(
            eu <= bound && ev <= bound,
            "{name}: error ({eu}, {ev}) above {bound}"
        );
    }
    let (first, last) = (results[0], results[results.len() - 1]);
    assert!(
        last.0.max(last.1) < first.0.max(first.1),
        "{name}: error did not shrink with resolution"
    );
}

/// Reverses the winding (the grids below run so that row × column points inwards).
fn flipped(faces: Vec<[u32; 3]>) -> Vec<[u32; 3]> {
    faces.into_iter().map(|[a, b, c]| [a, c, b]).collect()
}

#[test]
fn sphere_curvature_is_exact() {
    // Vertices on a sphere: Max's weights give the radial normals exactly, so every edge's
    // normal difference is the edge over R and the per-face tensor is exactly I/R: the error
    // is rounding only, at every resolution, and every vertex is an umbilic.
    let radius = 1.5;
    for levels in 1..=4 {
        let (points, faces) = icosphere(radius, levels);
        let (eu, ev, h) = curvature_errors(&points, faces, |_, p| {
            assert!(p.umbilic);
            Some((
                (p.lambda_u + 1.0 / radius).abs(),
                (p.lambda_v + 1.0 / radius).abs(),
            ))
        });
        println!("sphere R=1.5: h = {h:.4}  max |Δλ_u| = {eu:.2e}  max |Δλ_v| = {ev:.2e}");
        // Positions pass through f32 (the importer's type): their ~1e-7 rounding, divided by
        // h twice (edge and normal differences), is all that is left.
        let bound = 1e-7 / (h * h);
        assert!(eu < bound && ev < bound, "({eu}, {ev}) above {bound}");
    }
}

/// Cylinder of radius 1 along z, `n` vertices around; `place(c, r, step)` gives (angle, z).
fn cylinder_errors(
    n: usize,
    mut place: impl FnMut(usize, usize, f64) -> (f64, f64),
) -> (f64, f64, f64) {
    let rows = n / 2;
    let step = std::f64::consts::TAU / n as f64;
    let mut points = Vec::new();
    for r in 0..rows {
        for c in 0..n {
            let (angle, z) = place(c, r, step);
            points.push(DVec3::new(angle.cos(), angle.sin(), z));
        }
    }
    let pts = points.clone();
    curvature_errors(
        &points,
        flipped(grid_faces(rows, n, false, true)),
        move |v, p| {
            let r = v / n;
            if r < 2 || r + 2 >= rows {
                return None;
            }
            // û runs around the axis (no z component); n̂ points outwards.
            assert!(
                p.dir_u.z.abs() < 0.35,
                "û {:?} not circumferential",
                p.dir_u
            );
            let outward = DVec3::new(pts[v].x, pts[v].y, 0.0).normalize();
            assert!(p.dir_u.cross(p.dir_v).dot(outward) > 0.99);
            Some(((p.lambda_u + 1.0).abs(), p.lambda_v.abs()))
        },
    )
}

#[test]
fn graded_cylinder_curvature_and_directions_converge() {
    // Spacing varying smoothly by ±25 % around and along, and columns twisting as they rise
    // (on an axis-aligned grid of any spacing the estimate is exact).
    let results: Vec<_> = [16usize, 32, 64]
        .iter()
        .map(|&n| {
            cylinder_errors(n, |c, r, step| {
                let (t, s) = (c as f64 * step, r as f64 * step);
                (
                    t + 0.25 * t.sin() + 0.5 * (s + s.sin()),
                    s + 0.25 * (2.0 * s).sin() / 2.0,
                )
            })
        })
        .collect();
    assert_shrinks("graded cylinder R=1", &results, 0.8, 2);
}

#[test]
fn jittered_cylinder_curvature_stays_bounded() {
    // Random jitter of ±25 % of the spacing: the irregularity does not fade with resolution,
    // and neither does the error of any such local estimator; it stays below 10 % of 1/R.
    for n in [16usize, 32, 64] {
        let mut rng = Lcg(n as u64);
        let (eu, ev, h) = cylinder_errors(n, |c, r, step| {
            let mut jitter = || 0.5 * step * (f64::from(rng.next()) - 0.5);
            (c as f64 * step + jitter(), r as f64 * step + jitter())
        });
        println!("jittered cylinder R=1: h = {h:.4}  max |Δλ_u| = {eu:.5}  max |Δλ_v| = {ev:.5}");
        assert!(eu < 0.1 && ev < 0.1);
    }
}

#[test]
fn torus_curvature_converges() {
    let (big, small) = (2.0f64, 0.6f64);
    let results: Vec<_> = [12usize, 24, 48]
        .iter()
        .map(|&n| {
            let (rows, cols) = (n, 3 * n);
            let mut points = Vec::new();
            let mut theta_of = Vec::new();
            for r in 0..rows {
                let theta = r as f64 / rows as f64 * std::f64::consts::TAU;
                for c in 0..cols {
                    let phi = c as f64 / cols as f64 * std::f64::consts::TAU;
                    let ring = big + small * theta.cos();
                    points.push(DVec3::new(
                        ring * phi.cos(),
                        ring * phi.sin(),
                        small * theta.sin(),
                    ));
                    theta_of.push(theta);
                }
            }
            curvature_errors(
                &points,
                flipped(grid_faces(rows, cols, true, true)),
                move |v, p| {
                    let theta = theta_of[v];
                    // Outward normal: tube curvature −1/r, the other −cos θ / (R + r cos θ).
                    let tube = -1.0 / small;
                    let other = -theta.cos() / (big + small * theta.cos());
                    Some(((p.lambda_u - tube).abs(), (p.lambda_v - other).abs()))
                },
            )
        })
        .collect();
    assert_shrinks("torus R=2 r=0.6", &results, 0.8, 2);
}

#[test]
fn saddle_curvature_converges() {
    // z = (x² − y²) / 2 over [−1, 1]², normals up; checked away from the border.
    let results: Vec<_> = [17usize, 33, 65]
        .iter()
        .map(|&n| {
            let coord = |i: usize| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
            let points: Vec<DVec3> = (0..n * n)
                .map(|k| {
                    let (x, y) = (coord(k / n), coord(k % n));
                    DVec3::new(x, y, 0.5 * (x * x - y * y))
                })
                .collect();
            let pts = points.clone();
            curvature_errors(&points, grid_faces(n, n, false, false), move |v, p| {
                let (x, y) = (pts[v].x, pts[v].y);
                if x.abs() > 0.75 || y.abs() > 0.75 {
                    return None;
                }
                let (ku, kv) = monge_curvatures(x, -y, 1.0, 0.0, -1.0);
                // Near the diagonals |λ_1| ≈ |λ_2|: compare as an unordered pair.
                let straight = (p.lambda_u - ku).abs().max((p.lambda_v - kv).abs());
                let swapped = (p.lambda_u - kv).abs().max((p.lambda_v - ku).abs());
                let e = straight.min(swapped);
                Some((e, e))
            })
        })
        .collect();
    assert_shrinks("saddle", &results, 1.3, 2);
}

/// The jet by central differences of positions only.
fn finite_difference_jet(patch: &BezierPatch, u: f64, v: f64, h: f64) -> PatchJet {
    let p = |du: f64, dv: f64| patch.position(u + du, v + dv);
    PatchJet {
        position: p(0.0, 0.0),
        du: (p(h, 0.0) - p(-h, 0.0)) / (2.0 * h),
        dv: (p(0.0, h) - p(0.0, -h)) / (2.0 * h),
        duu: (p(h, 0.0) - 2.0 * p(0.0, 0.0) + p(-h, 0.0)) / (h * h),
        duv: (p(h, h) - p(h, -h) - p(-h, h) + p(-h, -h)) / (4.0 * h * h),
        dvv: (p(0.0, h) - 2.0 * p(0.0, 0.0) + p(0.0, -h)) / (h * h),
    }
}

#[test]
fn bezier_curvature_matches_finite_differences() {
    let Some(teapot) = load_patches("teapot.bpt") else {
        return;
    };
    let mut rng = Lcg(7);
    let mut checked = 0;
    for patch in &teapot.patches {
        for _ in 0..20 {
            let (u, v) = (
                0.05 + 0.9 * f64::from(rng.next()),
                0.05 + 0.9 * f64::from(rng.next()),
            );
            let Some(exact) = patch.principal_at(u, v, 1e-12) else {
                continue;
            };
            if exact.uv != [u, v] {
                continue;
            }
            let p = exact.principal;
            let scale = p.lambda_u.abs().max(1.0 / patch.scale());
            // 1. Same fundamental-form formulas on a jet from position differences.
            let fd = principal_of_jet(&finite_difference_jet(patch, u, v, 1e-4), 1e-12, [u, v])
                .principal;
            assert!(
                (fd.lambda_u - p.lambda_u).abs() < 1e-5 * scale,
                "λ_u {} vs {}",
                fd.lambda_u,
                p.lambda_u
            );
            assert!(
                (fd.lambda_v - p.lambda_v).abs() < 1e-5 * scale,
                "λ_v {} vs {}",
                fd.lambda_v,
                p.lambda_v
            );
            // 2. Independent of those formulas: the unit normal differentiated along û and v̂
            //    must be −λ û and −λ v̂ (dN(û) = −λ_u û).
            let jet = patch.jet(u, v);
            for (dir, lambda) in [(p.dir_u, p.lambda_u), (p.dir_v, p.lambda_v)] {
                let (a, b) = parameter_direction(&jet, dir);
                let t = 1e-5;
                let normal = |s: f64| {
                    let j = patch.jet(u + s * a, v + s * b);
                    j.du.cross(j.dv).normalize()
                };
                let dn = (normal(t) - normal(-t)) / (2.0 * t);
                assert!(
                    (dn + dir * lambda).length() < 1e-4 * scale,
                    "dN = {dn:?}, −λ t̂ = {:?}",
                    -dir * lambda
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 500, "only {checked} points checked");
}

/// Parameter step (a, b) with S_u a + S_v b = dir (least squares on the tangent plane).
fn parameter_direction(jet: &PatchJet, dir: DVec3) -> (f64, f64) {
    let (e, f, g) = (jet.du.dot(jet.du), jet.du.dot(jet.dv), jet.dv.dot(jet.dv));
    let (r1, r2) = (jet.du.dot(dir), jet.dv.dot(dir));
    let det = e * g - f * f;
    ((g * r1 - f * r2) / det, (e * r2 - f * r1) / det)
}
