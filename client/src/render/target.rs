//! An offscreen colour target (no window) and its read-back into a [`RenderedImage`]: the
//! texture is copied into a buffer with rows padded to wgpu's 256-byte alignment, mapped,
//! and unpadded (BGRA formats swizzled to RGBA).

use wgpu::{Device, Queue, Texture, TextureFormat, TextureView};

use super::RenderError;
use super::gpu::map_blocking;
use super::image::RenderedImage;

/// A `size`-pixel texture the renderer can draw into and the viewer can sample.
pub struct OffscreenTarget {
    pub texture: Texture,
    pub view: TextureView,
    pub size: [u32; 2],
    pub format: TextureFormat,
}

impl OffscreenTarget {
    pub fn new(device: &Device, size: [u32; 2], format: TextureFormat) -> Self {
        let size = size.map(|v| v.max(1));
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("cas offscreen"),
            size: wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        OffscreenTarget {
            texture,
            view,
            size,
            format,
        }
    }

    /// Copies the texture back (blocking). Only 4-byte RGBA/BGRA formats.
    pub fn read(&self, device: &Device, queue: &Queue) -> Result<RenderedImage, RenderError> {
        let bgra = match self.format {
            TextureFormat::Rgba8Unorm | TextureFormat::Rgba8UnormSrgb => false,
            TextureFormat::Bgra8Unorm | TextureFormat::Bgra8UnormSrgb => true,
            f => return Err(RenderError::Image(format!("cannot read back {f:?}"))),
        };
        let [w, h] = self.size;
        let row = u64::from(w) * 4;
        let padded = row.next_multiple_of(u64::from(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT));
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cas image readback"),
            size: padded * u64::from(h),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            self.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded as u32),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        queue.submit([encoder.finish()]);
        map_blocking(device, &buffer)?;
        let mut rgba = Vec::with_capacity((row * u64::from(h)) as usize);
        {
            let view = buffer
                .get_mapped_range(..)
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
            for y in 0..h as usize {
                let start = y * padded as usize;
                rgba.extend_from_slice(&view[start..start + row as usize]);
            }
        }
        buffer.unmap();
        if bgra {
            for p in rgba.chunks_exact_mut(4) {
                p.swap(0, 2);
            }
        }
        Ok(RenderedImage {
            width: w,
            height: h,
            rgba,
        })
    }
}
