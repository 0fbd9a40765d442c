//! `cas-shaders` holds every WGSL shader of the project, embedded with `include_str!`, and the
//! `#[repr(C)]` Pod mirrors of the structs the shaders share with the host. WGSL has no
//! `#include`, so each pipeline's module is the concatenation of the shared pieces it needs;
//! [`MODULES`] lists every assembled module so one test can validate them all with naga.

pub mod types;

/// Point generation: cull, Table 3.1 count (grown past 4 px), atomic allocation, §3.2.2 sampling.
pub const GENERATE: &str = concat!(
    include_str!("../wgsl/common.wgsl"),
    include_str!("../wgsl/cull.wgsl"),
    include_str!("../wgsl/sprite.wgsl"),
    include_str!("../wgsl/sample.wgsl"),
    include_str!("../wgsl/generate.wgsl"),
);

/// Drawing generated points as 1.8 px squares, shaded from their normals.
pub const POINTS: &str = concat!(
    include_str!("../wgsl/common.wgsl"),
    include_str!("../wgsl/shading.wgsl"),
    include_str!("../wgsl/sprite.wgsl"),
    include_str!("../wgsl/points.wgsl"),
);

/// Inspection views of the cut: node means, square and elliptical splats, ellipsoids.
pub const NODES: &str = concat!(
    include_str!("../wgsl/common.wgsl"),
    include_str!("../wgsl/shading.wgsl"),
    include_str!("../wgsl/sprite.wgsl"),
    include_str!("../wgsl/nodes.wgsl"),
);

/// Vertex pulling: points generated in the vertex shader, no intermediate buffer.
pub const PULL: &str = concat!(
    include_str!("../wgsl/common.wgsl"),
    include_str!("../wgsl/cull.wgsl"),
    include_str!("../wgsl/shading.wgsl"),
    include_str!("../wgsl/sprite.wgsl"),
    include_str!("../wgsl/sample.wgsl"),
    include_str!("../wgsl/pull.wgsl"),
);

/// Differential points (§5.1) and the §6.1 splatting primitives: vertex pulling from the DP
/// buffer, the per-pixel normal of eq. 5.3, several lights. Self-contained (its own uniforms).
pub const DP: &str = include_str!("../wgsl/dp.wgsl");

/// Every assembled module with its name, for validation and labels.
pub const MODULES: &[(&str, &str)] = &[
    ("generate", GENERATE),
    ("points", POINTS),
    ("nodes", NODES),
    ("pull", PULL),
    ("dp", DP),
];

/// Every WGSL source file in the crate, so a test can check none is left out of [`MODULES`].
pub const FILES: &[&str] = &[
    "common.wgsl",
    "cull.wgsl",
    "dp.wgsl",
    "generate.wgsl",
    "nodes.wgsl",
    "points.wgsl",
    "pull.wgsl",
    "sample.wgsl",
    "shading.wgsl",
    "sprite.wgsl",
];
