//! Exact bytes of hand-built nodes (the wire format is a contract) and decoder rejections.

mod common;

use std::f64::consts::PI;

use cas_protocol::codebook::Codebooks;
use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};
use cas_protocol::sp::{CodecError, SigmaClassIds, SpColor, SpDecoder, SpEncoder, SpNode};
use common::frame_from_angles;
use glam::{Vec2, Vec3};

const IDENTITY: [Vec3; 3] = [Vec3::X, Vec3::Y, Vec3::Z];

/// Box 4 × 1 × 2 (10 bits on y), no colour.
fn model_a() -> ModelCodec {
    ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [0.0; 3],
            bbox_min: [0.0; 3],
            bbox_max: [4.0, 1.0, 2.0],
        },
        codebooks: Codebooks {
            sigma_p: vec![[1.0, 0.5, 0.25], [0.1, 0.05, 0.01]],
            sigma_n: vec![[0.2, 0.1], [0.05, 0.02]],
            sigma_c: vec![],
        },
        has_color: false,
    }
}

/// Cube [−1, 1]³ (tie: 10 bits on x), with colour.
fn model_b() -> ModelCodec {
    ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: QuantParams {
            offset: [0.0; 3],
            bbox_min: [-1.0; 3],
            bbox_max: [1.0; 3],
        },
        codebooks: Codebooks {
            sigma_p: vec![[1.0, 0.5, 0.25], [0.1, 0.05, 0.01], [0.3, 0.2, 0.1]],
            sigma_n: vec![[0.2, 0.1]],
            sigma_c: vec![[0.1, 0.05, 0.01], [0.2, 0.1, 0.05]],
        },
        has_color: true,
    }
}

fn node(
    mu_p: Vec3,
    frame_p: [Vec3; 3],
    sigma_p: [f32; 3],
    frame_n: [Vec3; 3],
    sigma_n: [f32; 2],
) -> SpNode {
    SpNode {
        mu_p,
        frame_p,
        sigma_p: sigma_p.into(),
        frame_n,
        sigma_n: Vec2::from(sigma_n),
        color: None,
    }
}

fn encode(codec: &ModelCodec, node: &SpNode) -> (SigmaClassIds, Vec<u8>) {
    let mut out = Vec::new();
    let classes = SpEncoder::new(codec).encode_nearest(node, &mut out);
    (classes, out)
}

#[test]
fn origin_identity_node_is_all_zero() {
    let n = node(Vec3::ZERO, IDENTITY, [1.0, 0.5, 0.25], IDENTITY, [0.2, 0.1]);
    let (classes, bytes) = encode(&model_a(), &n);
    assert_eq!(classes, SigmaClassIds { p: 0, n: 0, c: 0 });
    assert_eq!(bytes, [0u8; 13]);
}

#[test]
fn max_corner_south_pole_node() {
    // μ_p at the far corner → cells (2047, 1023, 2047) = 0xffff_ffff.
    // f_p: f³ = −ẑ (θ 255, φ 0), where x̂′ = −x̂; f¹ = −x̂ → ψ 0.
    // f_n: θ 64, φ 256, ψ 10 → 0x40_400a.  Classes 1, 1 → 0x001_001.
    let frame_p = [Vec3::NEG_X, Vec3::Y, Vec3::NEG_Z];
    let frame_n = frame_from_angles(64.0 * PI / 255.0, 256.0 * PI / 512.0, 10.0 * PI / 64.0);
    let n = node(
        Vec3::new(4.0, 1.0, 2.0),
        frame_p,
        [0.1, 0.05, 0.01],
        frame_n,
        [0.05, 0.02],
    );
    let (_, bytes) = encode(&model_a(), &n);
    assert_eq!(
        bytes,
        [
            0xff, 0xff, 0xff, 0xff, 0xff, 0x00, 0x00, 0x40, 0x40, 0x0a, 0x00, 0x10, 0x01
        ]
    );
}

#[test]
fn coloured_node() {
    // μ_p = 0 in [−1, 1]³: cells (512, 1024, 1024) → 0x8020_0400.
    // f_p: θ 200, φ 1000, ψ 63 → 0xc8_fa3f. f_n identity. Classes 2, 0 → 0x002_000.
    // Colour: f_c θ 5, φ 3, ψ 6 → 350; σ_c class 1; μ_c (1, 0, 0.25) → R 31, G 0, B 8.
    //   word = 350 << 22 | 1 << 16 | 31 << 11 | 8 = 0x5781_f808.
    let frame_p = frame_from_angles(200.0 * PI / 255.0, 1000.0 * PI / 512.0, 63.0 * PI / 64.0);
    let mut n = node(Vec3::ZERO, frame_p, [0.3, 0.2, 0.1], IDENTITY, [0.2, 0.1]);
    n.color = Some(SpColor {
        mu_c: Vec3::new(1.0, 0.0, 0.25),
        frame_c: frame_from_angles(5.0 * PI / 15.0, 3.0 * PI / 4.0, 6.0 * PI / 8.0),
        sigma_c: Vec3::new(0.2, 0.1, 0.05),
    });
    let (classes, bytes) = encode(&model_b(), &n);
    assert_eq!(classes, SigmaClassIds { p: 2, n: 0, c: 1 });
    assert_eq!(
        bytes,
        [
            0x80, 0x20, 0x04, 0x00, 0xc8, 0xfa, 0x3f, 0x00, 0x00, 0x00, 0x00, 0x20, 0x00, 0x57,
            0x81, 0xf8, 0x08
        ]
    );
    let decoded = SpDecoder::new(&model_b())
        .decode(&bytes)
        .expect("valid record");
    let color = decoded.color.expect("model has colour");
    assert_eq!(color.mu_c, Vec3::new(1.0, 0.0, 8.0 / 31.0));
    assert_eq!(color.sigma_c, Vec3::new(0.2, 0.1, 0.05));
    assert_eq!(decoded.sigma_p, Vec3::new(0.3, 0.2, 0.1));
}

#[test]
fn wrong_lengths_are_rejected() {
    let plain = SpDecoder::new(&model_a());
    let coloured = SpDecoder::new(&model_b());
    assert_eq!((plain.record_len(), coloured.record_len()), (13, 17));
    assert_eq!(
        plain.decode(&[0; 12]),
        Err(CodecError::WrongLength {
            expected: 13,
            got: 12
        })
    );
    assert_eq!(
        plain.decode(&[0; 17]),
        Err(CodecError::WrongLength {
            expected: 13,
            got: 17
        })
    );
    assert_eq!(
        coloured.decode(&[0; 13]),
        Err(CodecError::WrongLength {
            expected: 17,
            got: 13
        })
    );
    assert_eq!(
        plain.decode(&[]),
        Err(CodecError::WrongLength {
            expected: 13,
            got: 0
        })
    );
}

#[test]
fn out_of_range_classes_are_rejected() {
    let plain = SpDecoder::new(&model_a());
    let mut record = [0u8; 13];
    record[11] = 0x20; // σ_p class 2 of 2 entries
    assert_eq!(
        plain.decode(&record),
        Err(CodecError::ClassOutOfRange {
            field: "sigma_p",
            index: 2,
            len: 2
        })
    );
    let mut record = [0u8; 13];
    record[11] = 0x0f;
    record[12] = 0xff; // σ_n class 4095
    assert_eq!(
        plain.decode(&record),
        Err(CodecError::ClassOutOfRange {
            field: "sigma_n",
            index: 4095,
            len: 2
        })
    );
    let coloured = SpDecoder::new(&model_b());
    let mut record = [0u8; 17];
    record[14] = 0x3f; // σ_c class 63 of 2
    assert_eq!(
        coloured.decode(&record),
        Err(CodecError::ClassOutOfRange {
            field: "sigma_c",
            index: 63,
            len: 2
        })
    );
    // An empty codebook makes every record invalid rather than panicking.
    let mut empty = model_a();
    empty.codebooks.sigma_n.clear();
    assert!(matches!(
        SpDecoder::new(&empty).decode(&[0; 13]),
        Err(CodecError::ClassOutOfRange { .. })
    ));
}

#[test]
fn every_bit_pattern_decodes_or_errors_without_panic() {
    let decoder = SpDecoder::new(&model_b());
    let mut state = 0x9e37_79b9u32;
    for _ in 0..20_000 {
        let record: Vec<u8> = (0..17)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                state as u8
            })
            .collect();
        if let Ok(n) = decoder.decode(&record) {
            assert!(
                common::frame_defect(&n.frame_p) < 1e-5 && common::frame_defect(&n.frame_n) < 1e-5
            );
            assert!(n.mu_p.abs().max_element() <= 1.0);
        }
    }
}
