//! Bind group layouts and pipelines of the GPU renderer: the generation compute pass, the
//! point pipeline and the node inspection pipelines, all built once per (format, MSAA).

use wgpu::{
    BindGroupLayout, BindGroupLayoutEntry, BindingType, BufferBindingType, ComputePipeline, Device,
    PrimitiveTopology, RenderPipeline, ShaderStages, TextureFormat,
};

use crate::render::settings::RenderMode;

pub use crate::render::frame::DEPTH_FORMAT;

fn entry(binding: u32, visibility: ShaderStages, ty: BufferBindingType) -> BindGroupLayoutEntry {
    BindGroupLayoutEntry {
        binding,
        visibility,
        ty: BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn storage(binding: u32, visibility: ShaderStages, read_only: bool) -> BindGroupLayoutEntry {
    entry(
        binding,
        visibility,
        BufferBindingType::Storage { read_only },
    )
}

fn uniform(binding: u32, visibility: ShaderStages) -> BindGroupLayoutEntry {
    entry(binding, visibility, BufferBindingType::Uniform)
}

/// Everything compiled once.
pub struct Pipelines {
    pub generate_layout: BindGroupLayout,
    pub points_layout: BindGroupLayout,
    pub nodes_layout: BindGroupLayout,
    pub pull_layout: BindGroupLayout,
    pub generate: ComputePipeline,
    pub finalize: ComputePipeline,
    pub points: RenderPipeline,
    pub means: RenderPipeline,
    pub squares: RenderPipeline,
    pub ellipses: RenderPipeline,
    pub ellipsoids: RenderPipeline,
    pub pull: RenderPipeline,
}

impl Pipelines {
    pub fn new(device: &Device, format: TextureFormat, msaa: u32) -> Self {
        let c = ShaderStages::COMPUTE;
        let v = ShaderStages::VERTEX;
        let vf = ShaderStages::VERTEX | ShaderStages::FRAGMENT;
        let generate_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cas generate"),
            entries: &[
                uniform(0, c),
                uniform(1, c),
                storage(2, c, true),
                storage(3, c, false),
                storage(4, c, false),
                storage(5, c, false),
                storage(6, c, true),
            ],
        });
        let points_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cas points"),
            entries: &[uniform(0, vf), storage(1, v, true), storage(2, v, true)],
        });
        let nodes_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cas nodes"),
            entries: &[uniform(0, vf), storage(1, v, true), storage(2, v, true)],
        });
        let pull_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cas pull"),
            entries: &[
                uniform(0, vf),
                uniform(1, v),
                storage(2, v, true),
                storage(3, v, true),
            ],
        });
        let module = |label: &str, source: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        };
        let generate_module = module("cas generate", cas_shaders::GENERATE);
        let points_module = module("cas points", cas_shaders::POINTS);
        let nodes_module = module("cas nodes", cas_shaders::NODES);
        let pull_module = module("cas pull", cas_shaders::PULL);
        let layout = |l: &BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(l)],
                immediate_size: 0,
            })
        };
        let generate_pl = layout(&generate_layout);
        let compute = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&generate_pl),
                module: &generate_module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let points_pl = layout(&points_layout);
        let nodes_pl = layout(&nodes_layout);
        let pull_pl = layout(&pull_layout);
        let raster = RasterSpec {
            device,
            format,
            msaa,
        };
        Pipelines {
            generate: compute("cs_generate"),
            finalize: compute("cs_finalize"),
            points: raster.build(&points_pl, &points_module, "vs_point", "fs_color", true),
            means: raster.build(&nodes_pl, &nodes_module, "vs_mean", "fs_node", true),
            squares: raster.build(&nodes_pl, &nodes_module, "vs_square", "fs_node", true),
            ellipses: raster.build(&nodes_pl, &nodes_module, "vs_ellipse", "fs_ellipse", true),
            ellipsoids: raster.build(&nodes_pl, &nodes_module, "vs_ellipsoid", "fs_node", false),
            pull: raster.build(&pull_pl, &pull_module, "vs_pull", "fs_pull", false),
            generate_layout,
            points_layout,
            nodes_layout,
            pull_layout,
        }
    }

    /// The pipeline of a node inspection mode (`None` for generated points).
    pub fn node_view(&self, mode: RenderMode) -> Option<(&RenderPipeline, u32)> {
        match mode {
            RenderMode::Points => None,
            RenderMode::NodeMeans => Some((&self.means, 4)),
            RenderMode::SquareSplats => Some((&self.squares, 4)),
            RenderMode::EllipticalSplats => Some((&self.ellipses, 4)),
            RenderMode::Ellipsoids => Some((&self.ellipsoids, ELLIPSOID_VERTICES)),
        }
    }
}

/// Vertices per node of the vertex-pulling draw: `MAX_POINTS` × 6 in pull.wgsl.
pub const PULL_VERTICES: u32 = cas_shaders::types::PULL_MAX_POINTS * 6;

/// `ELLIPSOID_VERTICES` of nodes.wgsl.
const ELLIPSOID_VERTICES: u32 = 288;

struct RasterSpec<'a> {
    device: &'a Device,
    format: TextureFormat,
    msaa: u32,
}

impl RasterSpec<'_> {
    fn build(
        &self,
        layout: &wgpu::PipelineLayout,
        module: &wgpu::ShaderModule,
        vs: &str,
        fs: &str,
        strip: bool,
    ) -> RenderPipeline {
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(vs),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState {
                    topology: if strip {
                        PrimitiveTopology::TriangleStrip
                    } else {
                        PrimitiveTopology::TriangleList
                    },
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: self.msaa,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: self.format,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
    }
}
