//! A rendered RGBA8 image as read back (or rasterised in software), with the measures the
//! tests and tools compare images by: the silhouette (alpha marks covered pixels), IoU of two
//! silhouettes and mean colours.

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
