//! The SP codec on real geometry: one node per triangle of the Stanford Bunny (centroid as μ_p,
//! face normal as f_p³ and f_n³, first edge as f¹), so positions and orientations follow a
//! real scan rather than a synthetic distribution. Prints the measured worst errors.

mod common;

use cas_protocol::codebook::Codebooks;
use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};
use cas_protocol::sp::frame_code::{FrameBits, FrameCodec};
use cas_protocol::sp::position_code::max_position_error;
use cas_protocol::sp::{SpDecoder, SpEncoder, SpNode};
use common::{angle_between, frame_defect};
use glam::{Vec2, Vec3};

/// Vertices and triangles of a plain OBJ file (`v x y z`, `f a b c` with optional `/…`).
fn read_obj(text: &str) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        match fields.next() {
            Some("v") => {
                let xyz: Vec<f32> = fields.take(3).filter_map(|t| t.parse().ok()).collect();
                if let [x, y, z] = xyz[..] {
                    vertices.push(Vec3::new(x, y, z));
                }
            }
            Some("f") => {
                let idx: Vec<usize> = fields
                    .filter_map(|t| t.split('/').next()?.parse::<usize>().ok()?.checked_sub(1))
                    .collect();
                if let [a, b, c] = idx[..] {
                    faces.push([a, b, c]);
                }
            }
            _ => {}
        }
    }
    (vertices, faces)
}

#[test]
fn bunny_faces_round_trip_within_bounds() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let text = std::fs::read_to_string(data.join("meshes/bunny.obj")).expect("bunny.obj readable");
    let (vertices, faces) = read_obj(&text);
    assert_eq!((vertices.len(), faces.len()), (35_947, 69_451));

    let (lo, hi) = vertices
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    let model = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [0.0; 3],
            bbox_min: lo.to_array(),
            bbox_max: hi.to_array(),
        },
        codebooks: Codebooks {
            sigma_p: vec![[1e-3, 5e-4, 1e-5]],
            sigma_n: vec![[0.1, 0.05]],
            sigma_c: vec![],
        },
        has_color: false,
    };
    let (encoder, decoder) = (SpEncoder::new(&model), SpDecoder::new(&model));
    let frame_codec = FrameCodec::new(FrameBits::SPATIAL);
    let (mut worst_position, mut worst_f3, mut worst_f1, mut worst_defect) =
        (0f32, 0f32, 0f32, 0f32);
    let mut bytes = Vec::with_capacity(13);
    let mut tested = 0;
    for [a, b, c] in faces {
        let (a, b, c) = (vertices[a], vertices[b], vertices[c]);
        let Some(f3) = (b - a).cross(c - a).try_normalize() else {
            continue;
        };
        let Some(f1) = (b - a).reject_from(f3).try_normalize() else {
            continue;
        };
        let frame = [f1, f3.cross(f1), f3];
        let node = SpNode {
            mu_p: (a + b + c) / 3.0,
            frame_p: frame,
            sigma_p: Vec3::new(1e-3, 5e-4, 1e-5),
            frame_n: frame,
            sigma_n: Vec2::new(0.1, 0.05),
            color: None,
        };
        bytes.clear();
        encoder.encode_nearest(&node, &mut bytes);
        let decoded = decoder.decode(&bytes).expect("valid record");
        worst_position = worst_position.max((decoded.mu_p - node.mu_p).length());
        worst_f3 = worst_f3.max(angle_between(decoded.frame_p[2], f3));
        worst_f1 = worst_f1
            .max(angle_between(decoded.frame_p[0], f1).min(angle_between(decoded.frame_p[0], -f1)));
        worst_defect = worst_defect
            .max(frame_defect(&decoded.frame_p))
            .max(frame_defect(&decoded.frame_n));
        tested += 1;
    }
    println!(
        "bunny: {tested} nodes; worst position error {worst_position:.3e} (bound {:.3e}), f3 {worst_f3:.5} rad \
         (bound {:.5}), f1 {worst_f1:.5} rad (bound {:.5}), frame defect {worst_defect:.1e}",
        max_position_error(&model.quant),
        frame_codec.max_axis3_error_rad(),
        frame_codec.max_axis1_error_rad(),
    );
    assert!(tested > 69_000);
    assert!(worst_position <= max_position_error(&model.quant));
    assert!(f64::from(worst_f3) <= frame_codec.max_axis3_error_rad() + 2e-5);
    assert!(f64::from(worst_f1) <= frame_codec.max_axis1_error_rad() + 2e-5);
    assert!(worst_defect <= 1e-5);
}
