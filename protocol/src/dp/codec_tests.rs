//! Measured error bounds of the DP record against its float reference, and robustness of the
//! decoder on arbitrary bytes.

use glam::Vec3;
use proptest::prelude::*;

use super::*;
use crate::quant::QuantParams;

const BOX_MIN: [f32; 3] = [-2.0, -1.0, 0.5];
const BOX_MAX: [f32; 3] = [3.0, 1.5, 4.0];
const EPSILON: f32 = 0.02;
const DELTA: f32 = 0.3;

fn quant() -> QuantParams {
    QuantParams {
        offset: [0.0; 3],
        bbox_min: BOX_MIN,
        bbox_max: BOX_MAX,
    }
}

fn params() -> DpCodecParams {
    DpCodecParams {
        epsilon: EPSILON,
        delta: DELTA,
        lambda_min: 1e-3,
        lambda_max: 1e3,
        extent_min: 1e-4,
        extent_max: 1.0,
    }
}

/// A float uniform on [lo, hi], drawn through an integer: proptest's own float range sampler
/// (1.12) can trip its internal assertion `self.low - result < initial.step` for some seeds.
fn uniform(lo: f32, hi: f32) -> impl Strategy<Value = f32> + Clone {
    const STEPS: u32 = 1 << 24;
    (0..=STEPS).prop_map(move |i| {
        let t = f64::from(i) / f64::from(STEPS);
        ((f64::from(lo) + (f64::from(hi) - f64::from(lo)) * t) as f32).clamp(lo, hi)
    })
}

fn unit(theta: f32, phi: f32) -> Vec3 {
    Vec3::new(
        phi.cos() * theta.sin(),
        phi.sin() * theta.sin(),
        theta.cos(),
    )
}

prop_compose! {
    fn arb_node()(
        t in [uniform(0.0, 1.0), uniform(0.0, 1.0), uniform(0.0, 1.0)],
        theta in uniform(0.0, std::f32::consts::PI),
        phi in uniform(0.0, std::f32::consts::TAU),
        spin in uniform(0.0, std::f32::consts::TAU),
        log_lambda in uniform(-6.9, 6.9),
        negative in any::<bool>(),
        rho in uniform(-1.0, 1.0),
        explicit in proptest::option::of([uniform(1e-4, 1.0), uniform(1e-4, 1.0)]),
    ) -> DpNode {
        let position = Vec3::from(std::array::from_fn(|i| BOX_MIN[i] + t[i] * (BOX_MAX[i] - BOX_MIN[i])));
        let normal = unit(theta, phi);
        let (a, b) = normal.any_orthonormal_pair();
        let dir_u = a * spin.cos() + b * spin.sin();
        let dir_v = normal.cross(dir_u);
        let lambda_u = if negative { -log_lambda.exp() } else { log_lambda.exp() };
        let lambda_v = rho * lambda_u;
        let half_extent = explicit.unwrap_or_else(|| curvature_half_extents(lambda_u, lambda_v, EPSILON, DELTA));
        DpNode { position, dir_u, dir_v, lambda_u, lambda_v, half_extent }
    }
}

/// Largest angle between two unit vectors, radians.
fn angle(a: Vec3, b: Vec3) -> f32 {
    a.dot(b).clamp(-1.0, 1.0).acos()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn record_error_is_bounded(node in arb_node()) {
        let encoder = DpEncoder::new(&quant(), &params()).unwrap();
        let decoder = DpDecoder::new(&quant(), &params()).unwrap();
        let mut bytes = Vec::new();
        let len = encoder.encode(&node, &mut bytes).unwrap();
        prop_assert!(len == DP_MIN_RECORD_BYTES || len == DP_MAX_RECORD_BYTES);
        let (decoded, used) = decoder.decode(&bytes).unwrap();
        prop_assert_eq!(used, len);

        // Position: half a 16-bit step per axis.
        for axis in 0..3 {
            let step = (BOX_MAX[axis] - BOX_MIN[axis]) / 65535.0;
            prop_assert!((decoded.position[axis] - node.position[axis]).abs() <= 0.5 * step + 1e-6);
        }
        // Frame: orthonormal and right-handed; normal within 0.9°, û within 1.5° (measured max
        // over 10⁶ random frames: 0.76° and 1.05°, mean normal error 0.25°) up to the sign of (û, v̂).
        prop_assert!(decoded.dir_u.dot(decoded.dir_v).abs() < 1e-5);
        prop_assert!(angle(decoded.normal(), node.normal()) <= 0.9f32.to_radians());
        let u_error = angle(decoded.dir_u, node.dir_u).min(angle(-decoded.dir_u, node.dir_u));
        prop_assert!(u_error <= 1.5f32.to_radians());
        // λ_u: sign kept, relative error below half a 15-bit log step (2.1e-4 for 10⁶ range).
        prop_assert_eq!(decoded.lambda_u < 0.0, node.lambda_u < 0.0);
        prop_assert!((decoded.lambda_u / node.lambda_u - 1.0).abs() <= 2.2e-4);
        // ρ: one step of 1/127 (the encoder may take the neighbouring code, see codec).
        prop_assert!((decoded.rho() - node.rho()).abs() <= 1.0 / 127.0 + 1e-5);
        // Rectangle: never smaller than the builder's (beyond the 1e-3 match tolerance), and at
        // most one explicit log step (3.7 %) larger.
        let step = (params().extent_max / params().extent_min).ln() / 254.0;
        for axis in 0..2 {
            let (have, want) = (decoded.half_extent[axis], node.half_extent[axis]);
            prop_assert!(have >= want * (1.0 - 1.1e-3), "axis {axis}: {have} < {want}");
            prop_assert!(have <= want * step.exp() * (1.0 + 1e-3) + 1e-7, "axis {axis}: {have} > {want}");
        }
    }

    #[test]
    fn block_round_trips_colours(nodes in proptest::collection::vec(arb_node(), 1..40), palette in 1u8..4) {
        let encoder = DpEncoder::new(&quant(), &params()).unwrap();
        let decoder = DpDecoder::new(&quant(), &params()).unwrap();
        let colors: Vec<[u8; 3]> = (0..nodes.len()).map(|i| [(i / 5) as u8 % palette, 7, 9]).collect();
        let block = encode_block(&encoder, &nodes, Some(&colors)).unwrap();
        let decoded = decode_block(&decoder, &block, true).unwrap();
        prop_assert_eq!(decoded.nodes.len(), nodes.len());
        prop_assert_eq!(decoded.colors.as_ref(), Some(&colors));
        let groups = colors.windows(2).filter(|w| w[0] != w[1]).count() + 1;
        let record_bytes: usize = decoded.record_offsets.iter().map(|&o| record_len(&block[o as usize..]).unwrap()).sum();
        // Each group costs a 1-byte count (< 128 records) and 3 colour bytes.
        prop_assert_eq!(block.len(), record_bytes + groups * 4);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200), has_color in any::<bool>()) {
        let decoder = DpDecoder::new(&quant(), &params()).unwrap();
        let _ = decode_block(&decoder, &bytes, has_color);
        let _ = decoder.decode(&bytes);
    }
}

#[test]
fn invalid_codes_are_errors() {
    let encoder = DpEncoder::new(&quant(), &params()).unwrap();
    let decoder = DpDecoder::new(&quant(), &params()).unwrap();
    let node = DpNode {
        position: Vec3::ZERO,
        dir_u: Vec3::X,
        dir_v: Vec3::Y,
        lambda_u: -2.0,
        lambda_v: -1.0,
        half_extent: [0.5, 0.25],
    };
    let mut bytes = Vec::new();
    assert_eq!(
        encoder.encode(&node, &mut bytes).unwrap(),
        DP_MAX_RECORD_BYTES
    );
    let mut bad_rho = bytes.clone();
    bad_rho[12] = 255;
    assert_eq!(decoder.decode(&bad_rho), Err(DpCodecError::BadRho));
    let mut bad_rect = bytes.clone();
    bad_rect[14] = 0;
    assert_eq!(decoder.decode(&bad_rect), Err(DpCodecError::BadRectangle));
    assert!(matches!(
        decoder.decode(&bytes[..14]),
        Err(DpCodecError::Truncated { .. })
    ));
    let nan = DpNode {
        lambda_u: f32::NAN,
        ..node
    };
    assert_eq!(
        encoder.encode(&nan, &mut bytes),
        Err(DpCodecError::NonFiniteNode)
    );
    let bad = DpCodecParams {
        epsilon: 1.5,
        ..params()
    };
    assert!(DpEncoder::new(&quant(), &bad).is_err());
    assert_eq!(
        DpCodecParams::from_bytes(&params().to_bytes()),
        Ok(params())
    );
}

#[test]
fn curvature_rectangle_costs_one_byte() {
    let encoder = DpEncoder::new(&quant(), &params()).unwrap();
    let lambda_u = -3.0;
    let lambda_v = -1.5;
    let node = DpNode {
        position: Vec3::new(0.1, 0.2, 1.0),
        dir_u: Vec3::Y,
        dir_v: Vec3::Z,
        lambda_u,
        lambda_v,
        half_extent: curvature_half_extents(lambda_u, lambda_v, EPSILON, DELTA),
    };
    let mut bytes = Vec::new();
    assert_eq!(
        encoder.encode(&node, &mut bytes).unwrap(),
        DP_MIN_RECORD_BYTES
    );
    assert_eq!(bytes[13], 0);
}
