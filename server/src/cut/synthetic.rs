//! A synthetic, fully balanced model for tests and benchmarks that must not depend on real
//! data: the square [−1, 1]² in the z = 0 plane, normal +z, bisected along its longer side
//! level by level. Every node of a level has the same σ, so the codebooks are one entry per
//! level and the encoded records decode back to the intended shape.

use std::f32::consts::SQRT_2;

use cas_protocol::codebook::Codebooks;
use cas_protocol::quant::{ModelKind, QuantParams};
use cas_protocol::sp::SpEncoder;
use cas_protocol::{ModelCodec, SpNode};
use glam::{Vec2, Vec3};

use super::{ModelError, ServedModel};

/// Half thickness of the plane's σ_p³ (a real scan is never perfectly flat).
const THICKNESS_SIGMA: f32 = 1e-4;

/// The plane tree with `depth` levels below the root (`2^(depth+1) − 1` nodes), each leaf
/// standing for `points_per_leaf` input points.
pub fn plane_model(
    name: &str,
    depth: u32,
    points_per_leaf: u64,
) -> Result<ServedModel, ModelError> {
    let depth = depth.min(24);
    let nodes = (1usize << (depth + 1)) - 1;
    let internal = (1usize << depth) - 1;
    // Rectangles in breadth-first order: [x0, y0, x1, y1].
    let mut rects = vec![[-1.0f32, -1.0, 1.0, 1.0]; nodes];
    for i in 0..internal {
        let [x0, y0, x1, y1] = rects[i];
        let (a, b) = if x1 - x0 >= y1 - y0 {
            let xm = 0.5 * (x0 + x1);
            ([x0, y0, xm, y1], [xm, y0, x1, y1])
        } else {
            let ym = 0.5 * (y0 + y1);
            ([x0, y0, x1, ym], [x0, ym, x1, y1])
        };
        rects[2 * i + 1] = a;
        rects[2 * i + 2] = b;
    }
    // σ of a uniform spread over width w is w/√12; level L has sides 2/2^⌈L/2⌉ × 2/2^⌊L/2⌋.
    let level_sigma = |level: u32| {
        let long = 2.0 / (1u32 << level.div_ceil(2)) as f32;
        let short = 2.0 / (1u32 << (level / 2)) as f32;
        [
            long.max(short) / 12f32.sqrt(),
            long.min(short) / 12f32.sqrt(),
            THICKNESS_SIGMA,
        ]
    };
    let codec = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [0.0; 3],
            bbox_min: [-1.0, -1.0, -1e-3],
            bbox_max: [1.0, 1.0, 1e-3],
        },
        codebooks: Codebooks {
            sigma_p: (0..=depth).map(level_sigma).collect(),
            sigma_n: vec![[0.02, 0.01]],
            sigma_c: Vec::new(),
        },
        has_color: false,
    };
    let encoder = SpEncoder::new(&codec);
    let mut records = Vec::with_capacity(nodes * encoder.record_len());
    for (i, &[x0, y0, x1, y1]) in rects.iter().enumerate() {
        let level = (i as u32 + 1).ilog2();
        let wide = x1 - x0 >= y1 - y0;
        let (f1, f2) = if wide {
            (Vec3::X, Vec3::Y)
        } else {
            (Vec3::Y, -Vec3::X)
        };
        let node = SpNode {
            mu_p: Vec3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0),
            frame_p: [f1, f2, Vec3::Z],
            sigma_p: level_sigma(level).into(),
            frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
            sigma_n: Vec2::new(0.02, 0.01),
            color: None,
        };
        encoder.encode(&node, encoder.classify(&node), &mut records);
    }
    let first_child = (0..nodes)
        .map(|i| if i < internal { 2 * i as u32 + 1 } else { 0 })
        .collect();
    let leaves = 1u64 << depth;
    ServedModel::from_parts(name, codec, first_child, records, leaves * points_per_leaf)
}

/// Distance from the plane's centre at which a camera with vertical field of view `fov_y_rad`
/// sees the whole square (its circumscribed circle) fill the view height.
pub fn framing_distance(fov_y_rad: f32) -> f32 {
    SQRT_2 / (0.5 * fov_y_rad).tan()
}
