//! A rendered RGBA8 image as read back (or rasterised in software), with the measures the
//! tests and tools compare images by: the silhouette (alpha marks covered pixels), IoU of two
//! silhouettes, holes inside a silhouette and mean colours.

use thiserror::Error;

/// Row-major RGBA8, top row first.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderedImage {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

#[derive(Debug, Error)]
#[error("image sizes differ: {0:?} vs {1:?}")]
pub struct SizeMismatch(pub [u32; 2], pub [u32; 2]);

impl RenderedImage {
    pub fn new(width: u32, height: u32, background: [u8; 4]) -> Self {
        let rgba = background.repeat(width as usize * height as usize);
        RenderedImage {
            width,
            height,
            rgba,
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = (y as usize * self.width as usize + x as usize) * 4;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }

    /// Covered pixels: alpha at least half (MSAA edges count when mostly covered).
    pub fn silhouette(&self) -> Vec<bool> {
        self.rgba.chunks_exact(4).map(|p| p[3] >= 128).collect()
    }

    pub fn covered_pixels(&self) -> usize {
        self.silhouette().iter().filter(|&&c| c).count()
    }

    /// Intersection over union of the two silhouettes (1 for two empty images).
    pub fn silhouette_iou(&self, other: &RenderedImage) -> Result<f64, SizeMismatch> {
        if (self.width, self.height) != (other.width, other.height) {
            return Err(SizeMismatch(
                [self.width, self.height],
                [other.width, other.height],
            ));
        }
        let (mut inter, mut union) = (0u64, 0u64);
        for (a, b) in self.silhouette().into_iter().zip(other.silhouette()) {
            inter += u64::from(a && b);
            union += u64::from(a || b);
        }
        Ok(if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        })
    }

    /// Holes in the surface: the share of background pixels among the pixels inside the
    /// silhouette, where a background pixel is inside when covered pixels lie within
    /// `reach_px` of it in all four axis directions (left, right, up, down). Concavities wider
    /// than `reach_px` are outside, so the measure counts gaps between points, not the
    /// shape's outline. 0 for an image with nothing covered.
    pub fn hole_fraction(&self, reach_px: u32) -> f64 {
        let covered = self.silhouette();
        let (w, h) = (self.width as usize, self.height as usize);
        let reach = reach_px as usize;
        // Distance to the nearest covered pixel in one direction along a line of `n` pixels
        // (`at(i)` the index of its i-th pixel), `usize::MAX` when there is none.
        let scan = |n: usize, at: &dyn Fn(usize) -> usize, out: &mut [usize], reverse: bool| {
            let mut last: Option<usize> = None;
            for k in 0..n {
                let i = if reverse { n - 1 - k } else { k };
                let idx = at(i);
                if covered[idx] {
                    last = Some(k);
                }
                out[idx] = last.map_or(usize::MAX, |l| k - l);
            }
        };
        let mut dists = [
            vec![0usize; w * h],
            vec![0; w * h],
            vec![0; w * h],
            vec![0; w * h],
        ];
        let [left, right, up, down] = &mut dists;
        for y in 0..h {
            scan(w, &|x| y * w + x, left, false);
            scan(w, &|x| y * w + x, right, true);
        }
        for x in 0..w {
            scan(h, &|y| y * w + x, up, false);
            scan(h, &|y| y * w + x, down, true);
        }
        let (mut inside, mut holes) = (0u64, 0u64);
        for i in 0..w * h {
            if covered[i] {
                inside += 1;
            } else if left[i] <= reach && right[i] <= reach && up[i] <= reach && down[i] <= reach {
                inside += 1;
                holes += 1;
            }
        }
        if inside == 0 {
            0.0
        } else {
            holes as f64 / inside as f64
        }
    }

    /// Mean RGB (0..1) over the pixels where `mask` is set; `None` when none is.
    pub fn mean_rgb(&self, mask: &[bool]) -> Option<[f64; 3]> {
        let mut sum = [0.0f64; 3];
        let mut n = 0u64;
        for (p, &m) in self.rgba.chunks_exact(4).zip(mask) {
            if m {
                for c in 0..3 {
                    sum[c] += f64::from(p[c]) / 255.0;
                }
                n += 1;
            }
        }
        (n > 0).then(|| sum.map(|s| s / n as f64))
    }

    /// Writes a PNG.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn save_png(&self, path: &std::path::Path) -> Result<(), super::RenderError> {
        ::image::save_buffer(
            path,
            &self.rgba,
            self.width,
            self.height,
            ::image::ColorType::Rgba8,
        )
        .map_err(|e| super::RenderError::Image(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(rows: &[&str]) -> RenderedImage {
        let mut img = RenderedImage::new(rows[0].len() as u32, rows.len() as u32, [0; 4]);
        for (y, row) in rows.iter().enumerate() {
            for (x, c) in row.bytes().enumerate() {
                if c == b'#' {
                    let i = (y * row.len() + x) * 4;
                    img.rgba[i..i + 4].copy_from_slice(&[200, 200, 200, 255]);
                }
            }
        }
        img
    }

    #[test]
    fn holes_are_enclosed_background() {
        let img = image(&["......", ".####.", ".#..#.", ".####.", "......"]);
        // 10 covered, 2 enclosed holes; the outside border is never inside.
        assert_eq!(img.hole_fraction(3), 2.0 / 12.0);
        // Out of reach (the hole's 2 px row needs reach ≥ 2 to the right): not a hole.
        assert_eq!(img.hole_fraction(1), 0.0);
        assert_eq!(image(&["###", "###"]).hole_fraction(4), 0.0);
        assert_eq!(image(&["...", "..."]).hole_fraction(4), 0.0);
        // A notch open on one side is outline, not a hole.
        let notch = image(&["#.#", "#.#", "###"]);
        assert_eq!(notch.hole_fraction(5), 0.0);
    }
}
