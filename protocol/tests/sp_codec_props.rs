//! Round-trip properties of the SP codec over random valid nodes, against error bounds
//! computed from the bit widths.

mod common;

use cas_protocol::codebook::Codebooks;
use cas_protocol::quant::{ModelCodec, ModelKind, QuantParams};
use cas_protocol::sp::frame_code::{FrameBits, FrameCodec};
use cas_protocol::sp::position_code::max_position_error;
use cas_protocol::sp::{SpColor, SpDecoder, SpEncoder, SpNode};
use cas_protocol::view::NodeBounds;
use common::{angle_between, frame_defect, frame_from_angles, uniform_f32, uniform_f64};
use glam::{Vec2, Vec3};
use proptest::prelude::*;

/// f32 slack on top of the analytic angle bounds (LUT values and products are rounded).
const ANGLE_SLACK_RAD: f64 = 2e-5;

fn frame() -> impl Strategy<Value = [Vec3; 3]> {
    // Uniform on the sphere for f³, uniform ψ over the whole turn.
    (
        uniform_f64(-1.0, 1.0),
        uniform_f64(0.0, std::f64::consts::TAU),
        uniform_f64(0.0, std::f64::consts::TAU),
    )
        .prop_map(|(z, phi, psi)| frame_from_angles(z.acos(), phi, psi))
}

fn descending<const D: usize>(lo: f32, hi: f32) -> impl Strategy<Value = [f32; D]> {
    proptest::array::uniform::<_, D>(uniform_f32(lo, hi)).prop_map(|mut v| {
        v.sort_by(|a, b| b.total_cmp(a));
        v.map(f32::exp)
    })
}

fn codec(has_color: bool) -> impl Strategy<Value = ModelCodec> {
    let axis = prop_oneof![1 => Just(0.0f32), 9 => uniform_f32(1e-3, 1e3)];
    (
        proptest::array::uniform3(uniform_f32(-1e4, 1e4)),
        proptest::array::uniform3(axis),
        proptest::collection::vec(descending::<3>(-12.0, 3.0), 1..64),
        proptest::collection::vec(descending::<2>(-6.0, 0.5), 1..64),
        proptest::collection::vec(descending::<3>(-8.0, 0.0), 1..64),
    )
        .prop_map(move |(min, extent, sigma_p, sigma_n, sigma_c)| ModelCodec {
            dp: None,
            kind: ModelKind::Statistical,
            quant: QuantParams {
                offset: [0.0; 3],
                bbox_min: min,
                bbox_max: [min[0] + extent[0], min[1] + extent[1], min[2] + extent[2]],
            },
            codebooks: Codebooks {
                sigma_p,
                sigma_n,
                sigma_c,
            },
            has_color,
        })
}

fn model_and_node() -> impl Strategy<Value = (ModelCodec, SpNode)> {
    any::<bool>().prop_flat_map(codec).prop_flat_map(|codec| {
        let q = codec.quant;
        let inside = proptest::array::uniform3(uniform_f32(0.0, 1.0)).prop_map(move |t| {
            Vec3::from_array(std::array::from_fn(|i| {
                q.bbox_min[i] + t[i] * (q.bbox_max[i] - q.bbox_min[i])
            }))
            .clamp(q.bbox_min.into(), q.bbox_max.into())
        });
        let color = (
            proptest::array::uniform3(uniform_f32(0.0, 1.0)),
            frame(),
            descending::<3>(-8.0, 0.0),
        )
            .prop_map(|(mu, frame_c, sigma)| SpColor {
                mu_c: mu.into(),
                frame_c,
                sigma_c: sigma.into(),
            });
        let has_color = codec.has_color;
        (
            Just(codec),
            inside,
            frame(),
            descending::<3>(-12.0, 3.0),
            frame(),
            descending::<2>(-6.0, 0.5),
            color,
        )
            .prop_map(
                move |(codec, mu_p, frame_p, sigma_p, frame_n, sigma_n, color)| {
                    let node = SpNode {
                        mu_p,
                        frame_p,
                        sigma_p: sigma_p.into(),
                        frame_n,
                        sigma_n: Vec2::from(sigma_n),
                        color: has_color.then_some(color),
                    };
                    (codec, node)
                },
            )
    })
}

/// Checks a decoded frame against its input with the bounds of `bits`.
fn check_frame(
    bits: FrameBits,
    input: &[Vec3; 3],
    decoded: &[Vec3; 3],
) -> Result<(), TestCaseError> {
    let codec = FrameCodec::new(bits);
    prop_assert!(
        frame_defect(decoded) <= 1e-5,
        "not orthonormal/right-handed: {decoded:?}"
    );
    let e3 = angle_between(input[2], decoded[2]);
    prop_assert!(
        f64::from(e3) <= codec.max_axis3_error_rad() + ANGLE_SLACK_RAD,
        "f3 error {e3}"
    );
    // f¹ is defined up to sign (ψ modulo π).
    let e1 = angle_between(input[0], decoded[0]).min(angle_between(-input[0], decoded[0]));
    prop_assert!(
        f64::from(e1) <= codec.max_axis1_error_rad() + ANGLE_SLACK_RAD,
        "f1 error {e1}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn round_trip_is_within_the_bit_width_bounds((model, node) in model_and_node()) {
        let encoder = SpEncoder::new(&model);
        let decoder = SpDecoder::new(&model);
        let mut bytes = Vec::new();
        let classes = encoder.encode_nearest(&node, &mut bytes);
        prop_assert_eq!(bytes.len(), if model.has_color { 17 } else { 13 });
        prop_assert_eq!(bytes.len(), encoder.record_len());
        let decoded = decoder.decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;

        let position_error = (decoded.mu_p - node.mu_p).length();
        prop_assert!(position_error <= max_position_error(&model.quant), "position error {position_error}");
        check_frame(FrameBits::SPATIAL, &node.frame_p, &decoded.frame_p)?;
        check_frame(FrameBits::SPATIAL, &node.frame_n, &decoded.frame_n)?;

        let books = &model.codebooks;
        prop_assert_eq!(decoded.sigma_p.to_array(), books.sigma_p[usize::from(classes.p)]);
        prop_assert_eq!(decoded.sigma_n.to_array(), books.sigma_n[usize::from(classes.n)]);
        match (node.color, decoded.color) {
            (Some(input), Some(out)) => {
                prop_assert_eq!(out.sigma_c.to_array(), books.sigma_c[usize::from(classes.c)]);
                check_frame(FrameBits::COLOR, &input.frame_c, &out.frame_c)?;
                for (i, bits) in [5u32, 6, 5].into_iter().enumerate() {
                    let bound = 0.5 / ((1u32 << bits) - 1) as f32 + 1e-6;
                    prop_assert!((out.mu_c[i] - input.mu_c[i]).abs() <= bound, "channel {i}");
                }
            }
            (None, None) => {}
            (a, b) => prop_assert!(false, "colour presence changed: {a:?} -> {b:?}"),
        }
    }

    #[test]
    fn re_encoding_a_decoded_node_is_stable((model, node) in model_and_node()) {
        // Decoded values sit on the grid, so a second pass must give the same bytes.
        let encoder = SpEncoder::new(&model);
        let decoder = SpDecoder::new(&model);
        let mut first = Vec::new();
        let classes = encoder.encode_nearest(&node, &mut first);
        let decoded = decoder.decode(&first).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut second = Vec::new();
        encoder.encode(&decoded, classes, &mut second);
        let again = decoder.decode(&second).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!((again.mu_p - decoded.mu_p).length() <= 1e-6 * (1.0 + decoded.mu_p.length()));
        prop_assert!(angle_between(again.frame_p[2], decoded.frame_p[2]) < 1e-4);
        prop_assert!(angle_between(again.frame_n[2], decoded.frame_n[2]) < 1e-4);
    }
}

/// Bit-exact comparison of culling data (NaN-safe).
fn bounds_bits(b: &NodeBounds) -> [u32; 11] {
    let v = [b.center, b.gamma_sigma_p, b.normal_axis];
    let mut out = [0u32; 11];
    for (i, x) in v.iter().flat_map(|v| v.to_array()).enumerate() {
        out[i] = x.to_bits();
    }
    out[9] = b.cone_sin.to_bits();
    out[10] = b.cone_cos.to_bits();
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn bounds_only_decoding_equals_the_full_decode(
        (model, node) in model_and_node(),
        noise in proptest::collection::vec(any::<u8>(), 17),
        flip in any::<bool>(),
    ) {
        // Valid records, and records with random bytes (class indices out of range included):
        // the same bounds bit for bit, or the same error.
        let decoder = SpDecoder::new(&model);
        let mut bytes = Vec::new();
        SpEncoder::new(&model).encode_nearest(&node, &mut bytes);
        if flip {
            let n = bytes.len();
            bytes.copy_from_slice(&noise[..n]);
        }
        let full = decoder.decode(&bytes).map(|n| bounds_bits(&NodeBounds::from_node(&n)));
        let fast = decoder.decode_bounds(&bytes).map(|b| bounds_bits(&b));
        prop_assert_eq!(full, fast);
        prop_assert_eq!(
            decoder.decode(&bytes[1..]).err(),
            decoder.decode_bounds(&bytes[1..]).err()
        );
    }
}

fn any_vec3() -> impl Strategy<Value = Vec3> {
    proptest::array::uniform3(any::<u32>().prop_map(f32::from_bits)).prop_map(Vec3::from_array)
}

proptest! {
    #[test]
    fn arbitrary_floats_never_panic_and_decode(
        model in codec(true),
        v in proptest::array::uniform8(any_vec3()),
        s in proptest::array::uniform2(any::<u64>().prop_map(|b| f32::from_bits(b as u32))),
    ) {
        // NaN, infinities and denormals anywhere: the encoder must still write a valid record.
        let node = SpNode {
            mu_p: v[0],
            frame_p: [v[1], v[2], v[3]],
            sigma_p: v[4],
            frame_n: [v[5], v[6], v[7]],
            sigma_n: Vec2::from(s),
            color: Some(SpColor { mu_c: v[1], frame_c: [v[2], v[3], v[4]], sigma_c: v[5] }),
        };
        let mut bytes = Vec::new();
        SpEncoder::new(&model).encode_nearest(&node, &mut bytes);
        let decoded = SpDecoder::new(&model).decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert!(decoded.mu_p.is_finite() && frame_defect(&decoded.frame_p) <= 1e-5);
    }
}
