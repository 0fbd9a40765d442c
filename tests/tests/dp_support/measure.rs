//! Image measures: PSNR of RGB images and the smoothness of a rendered normal field across
//! the seams between DPs (from a Normals and an Ids render of the same view).

use cas_client::render::RenderedImage;
use cas_client::render::dp::{decode_id, decode_normal};

/// PSNR (dB) of the RGB channels over every pixel (background included, as black).
pub fn psnr(a: &RenderedImage, b: &RenderedImage) -> f64 {
    let premultiplied = |p: &[u8], c: usize| f64::from(p[c]) * f64::from(p[3]) / 255.0;
    let mut sum = 0.0;
    let mut n = 0u64;
    for (p, q) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
        for c in 0..3 {
            let d = premultiplied(p, c) - premultiplied(q, c);
            sum += d * d;
            n += 1;
        }
    }
    let mse = sum / n.max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

/// Mean angles between the normals of 4-adjacent covered pixels, split by whether the two
/// pixels show the same DP (`interior`) or different DPs (`seam`).
#[derive(Clone, Copy, Debug, Default)]
pub struct SeamStats {
    pub seam_mean_deg: f64,
    pub interior_mean_deg: f64,
    pub seam_pairs: u64,
    pub interior_pairs: u64,
    /// Pairs left out for an angle above the cut-off (occlusion edges, creases).
    pub excluded_pairs: u64,
    /// Mean over seam pairs of how much more the rendered normals turn between the two
    /// pixels than the true surface's normals do there (0 when no reference was given).
    pub seam_excess_deg: f64,
    /// Mean angle between the rendered and the true normal over pixels both cover.
    pub normal_error_deg: f64,
}

fn angle_deg(a: glam::Vec3, b: glam::Vec3) -> f64 {
    f64::from(a.dot(b).clamp(-1.0, 1.0).acos()).to_degrees()
}

/// [`SeamStats`] of a single-sample Normals render and Ids render of one view. Pairs whose
/// normals differ by more than `max_deg` are left out of both means: those are occlusion
/// boundaries (one surface sheet in front of another) and the model's creases, which no
/// primitive should smooth. `truth` is the original surface's normal buffer of the same view
/// (`raster::RefOutput::Normals`), for the excess and error figures.
pub fn seam_stats(
    normals: &RenderedImage,
    ids: &RenderedImage,
    truth: Option<&RenderedImage>,
    max_deg: f64,
) -> SeamStats {
    let (w, h) = (normals.width, normals.height);
    let mut s = SeamStats::default();
    let (mut seam_sum, mut interior_sum, mut excess_sum) = (0.0, 0.0, 0.0);
    let (mut error_sum, mut error_n) = (0.0, 0u64);
    let true_normal = |x, y| truth.and_then(|t| decode_normal(t.pixel(x, y)));
    for y in 0..h {
        for x in 0..w {
            let (Some(n0), Some(i0)) = (
                decode_normal(normals.pixel(x, y)),
                decode_id(ids.pixel(x, y)),
            ) else {
                continue;
            };
            if let Some(t0) = true_normal(x, y) {
                error_sum += angle_deg(n0, t0);
                error_n += 1;
            }
            for (nx, ny) in [(x + 1, y), (x, y + 1)] {
                if nx >= w || ny >= h {
                    continue;
                }
                let (Some(n1), Some(i1)) = (
                    decode_normal(normals.pixel(nx, ny)),
                    decode_id(ids.pixel(nx, ny)),
                ) else {
                    continue;
                };
                let angle = angle_deg(n0, n1);
                if angle > max_deg {
                    s.excluded_pairs += 1;
                } else if i0 == i1 {
                    interior_sum += angle;
                    s.interior_pairs += 1;
                } else {
                    seam_sum += angle;
                    s.seam_pairs += 1;
                    if let (Some(t0), Some(t1)) = (true_normal(x, y), true_normal(nx, ny)) {
                        excess_sum += (angle - angle_deg(t0, t1)).max(0.0);
                    }
                }
            }
        }
    }
    s.seam_mean_deg = seam_sum / s.seam_pairs.max(1) as f64;
    s.interior_mean_deg = interior_sum / s.interior_pairs.max(1) as f64;
    s.seam_excess_deg = excess_sum / s.seam_pairs.max(1) as f64;
    s.normal_error_deg = error_sum / error_n.max(1) as f64;
    s
}
