//! Differential point rendering (§5.1) on lavapipe and in software: the per-pixel normal is
//! eq. 5.3 (`cas_protocol::dp::tangent_normal`), the silhouettes of the teapot and the bunny
//! match their original surfaces, both paths agree, the DP buffer updates incrementally, and
//! DP shading is smooth across rectangle seams where the flat primitives are not.

mod dp_support;

use cas_client::render::RenderedImage;
use cas_client::render::dp::{
    DpHeadless, DpOutput, DpPrimitive, DpRenderSettings, DpSoftwareRenderer, DpView, decode_normal,
};
use cas_protocol::dp::DpNode;
use cas_protocol::msg::Camera;
use dp_support::measure::{SeamStats, psnr, seam_stats};
use dp_support::raster::RefOutput;
use dp_support::{DpModel, keep, raster, shared_bunny, shared_teapot};
use glam::{Vec2, Vec3, Vec4Swizzles};

const SIZE: [u32; 2] = [256, 256];

fn gpu(msaa: u32) -> Option<DpHeadless> {
    match DpHeadless::new(Some(msaa)) {
        Ok(g) => Some(g),
        Err(e) => {
            println!("no GPU adapter, GPU checks skipped: {e}");
            None
        }
    }
}

fn settings(primitive: DpPrimitive, output: DpOutput) -> DpRenderSettings {
    DpRenderSettings {
        primitive,
        output,
        ..DpRenderSettings::default()
    }
}

/// Where the ray through pixel (x, y)'s centre meets the plane of `dp`, as (u, v) on it.
fn pixel_uv(dp: &DpNode, view: &DpView, x: u32, y: u32) -> Option<Vec2> {
    let [w, h] = SIZE.map(|v| v as f32);
    let ndc = Vec2::new(
        (x as f32 + 0.5) / w * 2.0 - 1.0,
        1.0 - (y as f32 + 0.5) / h * 2.0,
    );
    let inverse = view.clip_from_model.inverse();
    let unproject = |z: f32| {
        let p = inverse * ndc.extend(z).extend(1.0);
        p.xyz() / p.w
    };
    let (near, far) = (unproject(0.0), unproject(1.0));
    let dir = far - near;
    let denom = dir.dot(dp.normal());
    if denom.abs() < 1e-9 {
        return None;
    }
    let t = (dp.position - near).dot(dp.normal()) / denom;
    let hit = near + dir * t - dp.position;
    Some(Vec2::new(hit.dot(dp.dir_u), hit.dot(dp.dir_v)))
}

/// Largest angle (degrees) between the rendered and the reference normal inside the
/// rectangle, and the pixels whose coverage disagrees with the rectangle (away from edges).
fn normal_errors(image: &RenderedImage, dp: &DpNode, camera: &Camera) -> (f32, usize, usize) {
    let view = DpView::new(camera, SIZE);
    let [a, b] = dp.half_extent;
    let (mut worst, mut checked, mut wrong_coverage) = (0.0f32, 0, 0);
    for y in 0..SIZE[1] {
        for x in 0..SIZE[0] {
            let Some(uv) = pixel_uv(dp, &view, x, y) else {
                continue;
            };
            let inside = uv.x.abs() < a * 0.98 && uv.y.abs() < b * 0.98;
            let outside = uv.x.abs() > a * 1.02 || uv.y.abs() > b * 1.02;
            let got = decode_normal(image.pixel(x, y));
            match got {
                Some(n) if inside => {
                    let expected = dp.normal_at(uv.x, uv.y);
                    worst = worst.max(n.dot(expected).clamp(-1.0, 1.0).acos().to_degrees());
                    checked += 1;
                }
                Some(_) if outside => wrong_coverage += 1,
                None if inside => wrong_coverage += 1,
                _ => {}
            }
        }
    }
    (worst, checked, wrong_coverage)
}

#[test]
fn shader_normal_is_eq_5_3_and_the_quad_sits_on_the_tangent_plane() {
    // A bump, a saddle and a cylinder, each filling most of the view at an oblique angle;
    // |λ_u ψ| reaches past 1 at the corners, so the clamp of the contract is exercised too.
    let dir_u = Vec3::new(1.0, 0.2, 0.1).normalize();
    let dir_v = (Vec3::Y - dir_u * dir_u.y).normalize();
    let frame = |lambda_u: f32, lambda_v: f32| DpNode {
        position: Vec3::new(0.1, -0.05, 0.0),
        dir_u,
        dir_v,
        lambda_u,
        lambda_v,
        half_extent: [0.7, 0.5],
    };
    let camera = Camera {
        eye: [0.6, -0.4, 2.4],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.1,
        far: 10.0,
    };
    let mut gpu = gpu(1);
    for (lu, lv) in [(-1.8, -1.2), (1.5, -1.5), (-2.0, 0.0)] {
        let dp = frame(lu, lv);
        assert!(dp.normal().z > 0.5, "faces the camera");
        let normals = settings(DpPrimitive::Differential, DpOutput::Normals);
        let mut software = DpSoftwareRenderer::new(1);
        software.set_dps(&[dp], None).expect("set");
        let (soft, _) = software.render(&camera, SIZE, &normals);
        let (worst, checked, wrong) = normal_errors(&soft, &dp, &camera);
        println!(
            "λ = ({lu}, {lv}) software: max {worst:.3}° over {checked} px, {wrong} coverage errors"
        );
        assert!(checked > 10_000 && wrong == 0);
        assert!(worst < 1.0, "software normal off by {worst}°");
        if let Some(g) = gpu.as_mut() {
            g.renderer.set_dps(&[dp], None).expect("set");
            let (image, _) = g.render_image(&camera, SIZE, &normals).expect("render");
            keep(&image, &format!("dp-normal-{lu}-{lv}.png"));
            let (worst, checked, wrong) = normal_errors(&image, &dp, &camera);
            println!(
                "λ = ({lu}, {lv}) GPU: max {worst:.3}° over {checked} px, {wrong} coverage errors"
            );
            // 8-bit normals: ≤ 0.5/127.5 per component, about 0.4°; 1° leaves room for the
            // GPU's asin/sqrt precision.
            assert!(checked > 10_000 && wrong == 0);
            assert!(
                worst < 1.0,
                "shader normal off by {worst}° from tangent_normal"
            );
        }
    }
}

fn silhouette_checks(model: &DpModel) {
    let camera = model.camera();
    let shading = DpRenderSettings::default().shading;
    let reference = raster::rasterize(&model.surface, &camera, SIZE, &shading);
    keep(&reference, &format!("dp-{}-reference.png", model.name));
    let colors = model.colors.as_deref();
    let mut software = DpSoftwareRenderer::new(4);
    software.set_dps(&model.dps, colors).expect("set");
    let mut gpu = gpu(4);
    if let Some(g) = gpu.as_mut() {
        g.renderer.set_dps(&model.dps, colors).expect("set");
    }
    for primitive in DpPrimitive::ALL {
        let s = settings(primitive, DpOutput::Shaded);
        let (soft, soft_stats) = software.render(&camera, SIZE, &s);
        let soft_iou = soft.silhouette_iou(&reference).expect("size");
        let mut line = format!(
            "{} {:>14}: {} DPs, software IoU {soft_iou:.3} PSNR {:.1} dB ({:.0} ms)",
            model.name,
            primitive.label(),
            model.dps.len(),
            psnr(&soft, &reference),
            soft_stats.frame_ms
        );
        keep(
            &soft,
            &format!("dp-{}-{}-software.png", model.name, primitive.label()),
        );
        if let Some(g) = gpu.as_mut() {
            let (image, stats) = g.render_image(&camera, SIZE, &s).expect("render");
            keep(
                &image,
                &format!("dp-{}-{}-gpu.png", model.name, primitive.label()),
            );
            let iou = image.silhouette_iou(&reference).expect("size");
            let agree = image.silhouette_iou(&soft).expect("size");
            line += &format!(
                "; GPU IoU {iou:.3} PSNR {:.1} dB ({:.0} ms, {} B uploaded); GPU vs software IoU {agree:.3} PSNR {:.1} dB",
                psnr(&image, &reference),
                stats.frame_ms,
                stats.uploaded_bytes,
                psnr(&image, &soft)
            );
            if primitive == DpPrimitive::Differential {
                assert!(iou >= 0.95, "{}: GPU silhouette IoU {iou}", model.name);
                assert!(agree >= 0.98, "{}: GPU vs software IoU {agree}", model.name);
            } else {
                assert_eq!(stats.uploaded_bytes, 0, "an unchanged set uploads nothing");
            }
        }
        println!("{line}");
        if primitive == DpPrimitive::Differential {
            assert!(
                soft_iou >= 0.95,
                "{}: software silhouette IoU {soft_iou}",
                model.name
            );
        }
    }
}

#[test]
fn teapot_silhouette_matches_the_patches_on_both_paths() {
    if let Some(model) = shared_teapot() {
        silhouette_checks(model);
    }
}

#[test]
fn bunny_silhouette_matches_the_mesh_on_both_paths() {
    if let Some(model) = shared_bunny() {
        silhouette_checks(model);
    }
}

fn seams(
    model: &DpModel,
    gpu: &mut Option<DpHeadless>,
    primitive: DpPrimitive,
    truth: &RenderedImage,
) -> (SeamStats, SeamStats) {
    let camera = model.camera();
    let mut software = DpSoftwareRenderer::new(1);
    software.set_dps(&model.dps, None).expect("set");
    let render_soft = |software: &mut DpSoftwareRenderer, output| {
        software
            .render(&camera, SIZE, &settings(primitive, output))
            .0
    };
    let soft = seam_stats(
        &render_soft(&mut software, DpOutput::Normals),
        &render_soft(&mut software, DpOutput::Ids),
        Some(truth),
        45.0,
    );
    let hard = match gpu.as_mut() {
        Some(g) => {
            g.renderer.set_dps(&model.dps, None).expect("set");
            let mut render = |output| {
                g.render_image(&camera, SIZE, &settings(primitive, output))
                    .expect("render")
                    .0
            };
            let normals = render(DpOutput::Normals);
            keep(
                &normals,
                &format!("dp-{}-{}-normals.png", model.name, primitive.label()),
            );
            seam_stats(&normals, &render(DpOutput::Ids), Some(truth), 45.0)
        }
        None => soft,
    };
    (soft, hard)
}

/// `max_ratio`: the largest DP seam excess allowed, as a fraction of the flat primitives'.
fn seam_checks(model: &DpModel, max_ratio: f64) {
    let mut gpu = gpu(1);
    let truth = raster::rasterize_as(&model.surface, &model.camera(), SIZE, RefOutput::Normals);
    keep(&truth, &format!("dp-{}-true-normals.png", model.name));
    let mut by_primitive = Vec::new();
    for primitive in DpPrimitive::ALL {
        let (soft, hard) = seams(model, &mut gpu, primitive, &truth);
        println!(
            "{} {:>14}: seams {:.2}° (GPU) / {:.2}° (software) over {} pairs, excess over the surface {:.2}° / {:.2}°; within a DP {:.2}° / {:.2}°; normal error {:.2}° / {:.2}°; {} pairs above 45° left out",
            model.name,
            primitive.label(),
            hard.seam_mean_deg,
            soft.seam_mean_deg,
            hard.seam_pairs,
            hard.seam_excess_deg,
            soft.seam_excess_deg,
            hard.interior_mean_deg,
            soft.interior_mean_deg,
            hard.normal_error_deg,
            soft.normal_error_deg,
            hard.excluded_pairs
        );
        by_primitive.push((primitive, soft, hard));
    }
    // The seam figure asserted on is the excess: how much more the rendered normal turns
    // between two pixels of different DPs than the true surface's normal turns there. The raw
    // seam mean also holds the surface's own curvature, the same for every primitive.
    let excess = |p: DpPrimitive, gpu_path: bool| {
        by_primitive
            .iter()
            .find(|(q, _, _)| *q == p)
            .map(|(_, s, h)| {
                if gpu_path {
                    h.seam_excess_deg
                } else {
                    s.seam_excess_deg
                }
            })
            .unwrap_or(f64::NAN)
    };
    for gpu_path in [false, true] {
        let dp = excess(DpPrimitive::Differential, gpu_path);
        for flat in [DpPrimitive::FlatRectangle, DpPrimitive::Rectangle] {
            let other = excess(flat, gpu_path);
            assert!(
                dp < max_ratio * other,
                "{}: DP seam excess {dp:.2}° not below {max_ratio} × the {} primitive's {other:.2}°",
                model.name,
                flat.label()
            );
        }
    }
}

#[test]
fn teapot_dp_seams_are_smoother_than_flat_primitives() {
    // Exact curvatures from the patches: the seams nearly vanish.
    if let Some(model) = shared_teapot() {
        seam_checks(model, 0.3);
    }
}

#[test]
fn bunny_dp_seams_are_smoother_than_flat_primitives() {
    // Curvatures estimated on a scanned mesh are noisy, so neighbouring DPs extrapolate to
    // less consistent normals; the gain is smaller but still clear.
    if let Some(model) = shared_bunny() {
        seam_checks(model, 0.75);
    }
}

#[test]
fn the_dp_buffer_updates_slot_by_slot() {
    let Some(mut g) = gpu(1) else { return };
    let dp = |x: f32| DpNode {
        position: Vec3::new(x, 0.0, 0.0),
        dir_u: Vec3::X,
        dir_v: Vec3::Y,
        lambda_u: -1.0,
        lambda_v: -1.0,
        half_extent: [0.2, 0.2],
    };
    let camera = Camera {
        eye: [0.0, 0.0, 3.0],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.1,
        far: 10.0,
    };
    let s = settings(DpPrimitive::Differential, DpOutput::Ids);
    let dps: Vec<DpNode> = (0..3).map(|i| dp(i as f32 * 0.6 - 0.6)).collect();
    g.renderer.set_dps(&dps, None).expect("set");
    let (first, stats) = g.render_image(&camera, SIZE, &s).expect("render");
    assert_eq!(stats.uploaded_bytes, 3 * 64);
    g.renderer.set_dps(&dps, None).expect("set");
    assert_eq!(
        g.render(&camera, SIZE, &s).expect("render").uploaded_bytes,
        0
    );
    g.renderer.dps().clear_slot(1);
    // Slots 3 and 4 appear empty and are written too, so no stale record survives there.
    g.renderer.dps().set_slot(5, &dp(0.0), None).expect("slot");
    let (second, stats) = g.render_image(&camera, SIZE, &s).expect("render");
    assert_eq!((stats.uploaded_bytes, stats.dps), (4 * 64, 3));
    let centre = |image: &RenderedImage| cas_client::render::dp::decode_id(image.pixel(128, 128));
    assert_eq!((centre(&first), centre(&second)), (Some(1), Some(5)));
}
