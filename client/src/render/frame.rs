//! What every frame of both renderers (statistical points and differential points) shares:
//! the depth format, the multisampled colour and depth attachments kept for the last size,
//! and the render pass that clears them and resolves into the target.

use wgpu::{Device, TextureFormat, TextureView};

/// Depth buffer format of every pipeline.
pub const DEPTH_FORMAT: TextureFormat = TextureFormat::Depth32Float;

/// The attachments of the last frame size; rebuilt only when the size changes.
#[derive(Default)]
pub(crate) struct FrameAttachments {
    size: [u32; 2],
    msaa_color: Option<TextureView>,
    depth: Option<TextureView>,
}

impl FrameAttachments {
    /// The multisampled colour view (when `msaa` > 1) and the depth view for `size`.
    pub fn views(
        &mut self,
        device: &Device,
        size: [u32; 2],
        format: TextureFormat,
        msaa: u32,
    ) -> (Option<TextureView>, TextureView) {
        if let (true, Some(depth)) = (self.size == size, &self.depth) {
            return (self.msaa_color.clone(), depth.clone());
        }
        let texture = |format| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: None,
                    size: wgpu::Extent3d {
                        width: size[0],
                        height: size[1],
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: msaa,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let depth = texture(DEPTH_FORMAT);
        self.size = size;
        self.msaa_color = (msaa > 1).then(|| texture(format));
        self.depth = Some(depth.clone());
        (self.msaa_color.clone(), depth)
    }
}

/// The one render pass both renderers draw a frame in: colour cleared to `background` (linear
/// RGBA) and drawn into `msaa_color` resolved into `target` (or into `target` directly), depth
/// cleared to 1 and discarded afterwards.
pub(crate) fn begin_frame_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    target: &TextureView,
    msaa_color: Option<&TextureView>,
    depth: &TextureView,
    background: [f32; 4],
) -> wgpu::RenderPass<'e> {
    let [r, g, b, a] = background.map(f64::from);
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: msaa_color.unwrap_or(target),
            depth_slice: None,
            resolve_target: msaa_color.map(|_| target),
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}
