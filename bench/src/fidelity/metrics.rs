//! Image fidelity against a reference image of the same size: PSNR over the RGB of the whole
//! window (8-bit peak), SSIM of the luma (Wang et al. 2004: 8×8 windows at a stride of 4,
//! C1 = (0.01·255)², C2 = (0.03·255)², averaged over the windows), silhouette IoU, and the
//! hole fraction: the share of the reference's covered pixels the system leaves at background,
//! and the stray fraction: pixels the system draws more than [`STRAY_MARGIN_PX`] from any
//! pixel the reference covers (blocks sticking out of the silhouette), in the same unit.

use cas_client::render::RenderedImage;
use serde::Serialize;

/// One system's frame against the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Fidelity {
    pub psnr_db: f64,
    pub ssim: f64,
    pub silhouette_iou: f64,
    pub hole_fraction: f64,
    pub stray_fraction: f64,
}

/// Drawn pixels within this Chebyshev distance of the reference's silhouette are not stray: a
/// point at the rim of a surface reaches half its size (and a magnified one a little more)
/// past it.
pub const STRAY_MARGIN_PX: usize = 2;

const WINDOW: usize = 8;
const STRIDE: usize = 4;

/// Covered as the viewer's read-back counts it: alpha at least half.
fn covered(image: &RenderedImage, i: usize) -> bool {
    image.rgba[4 * i + 3] >= 128
}

fn luma(image: &RenderedImage, i: usize) -> f64 {
    let p = &image.rgba[4 * i..4 * i + 3];
    0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])
}

/// PSNR of `image` against `reference` in dB; infinite for identical images.
pub fn psnr_db(image: &RenderedImage, reference: &RenderedImage) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for i in 0..(image.width * image.height) as usize {
        for c in 0..3 {
            let d = f64::from(image.rgba[4 * i + c]) - f64::from(reference.rgba[4 * i + c]);
            sum += d * d;
            n += 1;
        }
    }
    let mse = sum / n.max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0 * 255.0 / mse).log10()
    }
}

/// Mean SSIM of the luma over 8×8 windows.
pub fn ssim(image: &RenderedImage, reference: &RenderedImage) -> f64 {
    let (w, h) = (image.width as usize, image.height as usize);
    let c1 = (0.01f64 * 255.0).powi(2);
    let c2 = (0.03f64 * 255.0).powi(2);
    let (mut total, mut windows) = (0.0, 0usize);
    let mut y = 0;
    while y + WINDOW <= h {
        let mut x = 0;
        while x + WINDOW <= w {
            let (mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for dy in 0..WINDOW {
                for dx in 0..WINDOW {
                    let i = (y + dy) * w + x + dx;
                    let (a, b) = (luma(image, i), luma(reference, i));
                    sa += a;
                    sb += b;
                    saa += a * a;
                    sbb += b * b;
                    sab += a * b;
                }
            }
            let n = (WINDOW * WINDOW) as f64;
            let (ma, mb) = (sa / n, sb / n);
            let va = saa / n - ma * ma;
            let vb = sbb / n - mb * mb;
            let cov = sab / n - ma * mb;
            total += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            windows += 1;
            x += STRIDE;
        }
        y += STRIDE;
    }
    if windows == 0 {
        1.0
    } else {
        total / windows as f64
    }
}

/// All four measures; `None` when the sizes differ.
pub fn compare(image: &RenderedImage, reference: &RenderedImage) -> Option<Fidelity> {
    if (image.width, image.height) != (reference.width, reference.height) {
        return None;
    }
    let n = (image.width * image.height) as usize;
    let (mut both, mut either, mut reference_px, mut holes) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..n {
        let (a, b) = (covered(image, i), covered(reference, i));
        both += usize::from(a && b);
        either += usize::from(a || b);
        reference_px += usize::from(b);
        holes += usize::from(b && !a);
    }
    Some(Fidelity {
        psnr_db: psnr_db(image, reference),
        ssim: ssim(image, reference),
        silhouette_iou: if either == 0 {
            1.0
        } else {
            both as f64 / either as f64
        },
        hole_fraction: if reference_px == 0 {
            0.0
        } else {
            holes as f64 / reference_px as f64
        },
        stray_fraction: if reference_px == 0 {
            0.0
        } else {
            stray_pixels(image, reference) as f64 / reference_px as f64
        },
    })
}

/// Pixels `image` covers that lie more than [`STRAY_MARGIN_PX`] from every pixel `reference`
/// covers: the reference's coverage is dilated by a square of that radius, separably.
fn stray_pixels(image: &RenderedImage, reference: &RenderedImage) -> usize {
    let (w, h) = (image.width as usize, image.height as usize);
    let r = STRAY_MARGIN_PX;
    let mut rows = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let lo = x.saturating_sub(r);
            let hi = (x + r).min(w - 1);
            rows[y * w + x] = (lo..=hi).any(|xx| covered(reference, y * w + xx));
        }
    }
    let mut stray = 0;
    for y in 0..h {
        let lo = y.saturating_sub(r);
        let hi = (y + r).min(h - 1);
        for x in 0..w {
            let near = (lo..=hi).any(|yy| rows[yy * w + x]);
            stray += usize::from(!near && covered(image, y * w + x));
        }
    }
    stray
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> Option<[u8; 3]>) -> RenderedImage {
        let mut img = RenderedImage::new(w, h, [0, 0, 0, 0]);
        for y in 0..h {
            for x in 0..w {
                if let Some(c) = f(x, y) {
                    let at = ((y * w + x) * 4) as usize;
                    img.rgba[at..at + 4].copy_from_slice(&[c[0], c[1], c[2], 255]);
                }
            }
        }
        img
    }

    #[test]
    fn identical_images_are_perfect() {
        let a = image(32, 32, |x, y| Some([(x * 8) as u8, (y * 8) as u8, 77]));
        let f = compare(&a, &a).expect("same size");
        assert!(f.psnr_db.is_infinite());
        assert!((f.ssim - 1.0).abs() < 1e-12);
        assert_eq!((f.silhouette_iou, f.hole_fraction), (1.0, 0.0));
    }

    #[test]
    fn known_answers() {
        // A uniform error of 16 on every channel: MSE 256, PSNR = 10 log10(255²/256).
        let a = image(16, 16, |_, _| Some([100, 100, 100]));
        let b = image(16, 16, |_, _| Some([116, 116, 116]));
        let expected = 10.0 * (255.0f64 * 255.0 / 256.0).log10();
        assert!((psnr_db(&a, &b) - expected).abs() < 1e-9);
        // Half of the reference's silhouette missing: IoU ½, holes ½.
        let reference = image(16, 16, |x, _| (x < 8).then_some([200, 200, 200]));
        let half = image(16, 16, |x, _| (x < 4).then_some([200, 200, 200]));
        let f = compare(&half, &reference).expect("size");
        assert!((f.silhouette_iou - 0.5).abs() < 1e-12);
        assert!((f.hole_fraction - 0.5).abs() < 1e-12);
        // Pixels outside the reference are not holes, but lower the IoU.
        let more = image(16, 16, |_, _| Some([200, 200, 200]));
        let f = compare(&more, &reference).expect("size");
        assert_eq!(f.hole_fraction, 0.0);
        assert!((f.silhouette_iou - 0.5).abs() < 1e-12);
        // Of the 8 columns past the reference's edge, the 2 nearest are within the margin.
        assert!((f.stray_fraction - 6.0 / 8.0).abs() < 1e-12);
        let rim = image(16, 16, |x, _| (x < 10).then_some([200, 200, 200]));
        assert_eq!(compare(&rim, &reference).expect("size").stray_fraction, 0.0);
        // One isolated block far outside: its pixels, over the reference's 128.
        let block = image(16, 16, |x, y| {
            (x < 8 || (x >= 13 && y < 2)).then_some([200, 200, 200])
        });
        let f = compare(&block, &reference).expect("size");
        assert!((f.stray_fraction - 6.0 / 128.0).abs() < 1e-12);
        // A structural change costs SSIM; a constant brightness offset far less.
        let stripes = image(32, 32, |x, _| {
            Some(if x % 2 == 0 { [255; 3] } else { [0; 3] })
        });
        let grey = image(32, 32, |_, _| Some([128; 3]));
        let brighter = image(32, 32, |x, _| {
            Some(if x % 2 == 0 { [255; 3] } else { [20; 3] })
        });
        assert!(ssim(&grey, &stripes) < 0.1);
        assert!(ssim(&brighter, &stripes) > 0.9);
        assert!(compare(&image(8, 8, |_, _| None), &stripes).is_none());
    }
}
