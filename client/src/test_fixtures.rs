//! Fixtures the crate's unit tests share: a tiny statistical model on the z = 0 plane and
//! records of its nodes.

use cas_protocol::codebook::Codebooks;
use cas_protocol::msg::{Camera, ModelInfo};
use cas_protocol::quant::{ModelKind, QuantParams};
use cas_protocol::sp::SpEncoder;
use cas_protocol::{ModelCodec, SpNode};
use glam::{Vec2, Vec3};

/// A model of `nodes` nodes in the unit box with one σ class of each kind.
pub fn plane_info(
    name: &str,
    kind: ModelKind,
    nodes: u64,
    max_depth: u32,
    input_points: u64,
) -> ModelInfo {
    ModelInfo {
        up: None,
        name: name.into(),
        codec: ModelCodec {
            dp: None,
            kind,
            quant: QuantParams {
                offset: [0.0; 3],
                bbox_min: [-1.0; 3],
                bbox_max: [1.0; 3],
            },
            codebooks: Codebooks {
                sigma_p: vec![[0.1, 0.05, 0.01]],
                sigma_n: vec![[0.05, 0.02]],
                sigma_c: Vec::new(),
            },
            has_color: false,
        },
        nodes,
        max_depth,
        input_points,
    }
}

/// The record of a node at `x` on the z = 0 plane, facing +z.
pub fn plane_record(x: f32) -> Vec<u8> {
    let node = SpNode {
        mu_p: Vec3::new(x, 0.0, 0.0),
        frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
        sigma_p: Vec3::new(0.1, 0.05, 0.01),
        frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
        sigma_n: Vec2::new(0.05, 0.02),
        color: None,
    };
    let codec = plane_info("plane", ModelKind::Statistical, 1, 0, 1).codec;
    let encoder = SpEncoder::new(&codec);
    let mut out = Vec::new();
    encoder.encode(&node, encoder.classify(&node), &mut out);
    out
}

/// A camera 3 units in front of the plane.
pub fn plane_camera() -> Camera {
    Camera {
        eye: [0.0, 0.0, 3.0],
        target: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 0.8,
        near: 0.01,
        far: 10.0,
    }
}

/// Every text one headless egui pass of `draw` lays out.
pub fn drawn_texts(draw: impl FnMut(&mut egui::Ui)) -> Vec<String> {
    fn collect(shape: &egui::Shape, out: &mut Vec<String>) {
        match shape {
            egui::Shape::Text(t) => out.push(t.galley.text().to_owned()),
            egui::Shape::Vec(v) => v.iter().for_each(|s| collect(s, out)),
            _ => {}
        }
    }
    let ctx = egui::Context::default();
    let output = ctx.run_ui(egui::RawInput::default(), draw);
    let mut texts = Vec::new();
    for clipped in &output.shapes {
        collect(&clipped.shape, &mut texts);
    }
    output.drop_without_applying_deltas();
    texts
}
