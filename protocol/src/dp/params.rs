//! Per-model parameters of the DP code (§4.1): the ε/δ tolerances the decoder needs to rebuild
//! rectangles that "follow from the curvatures", and the ranges of the two log-scale
//! quantizers (λ_u in 15 bits plus sign, explicit half extents in 8 bits). Fixed little-endian
//! layout of [`DP_CODEC_PARAMS_BYTES`] bytes so an archive section or a message can carry it.

use serde::{Deserialize, Serialize};

use super::codec::DpCodecError;
use super::node::DpNode;

/// Bytes of [`DpCodecParams::to_bytes`].
pub const DP_CODEC_PARAMS_BYTES: usize = 24;

/// Largest ratio `lambda_max / lambda_min` the builder's [`DpCodecParams::fit`] uses: 2^20
/// keeps the 15-bit log step at 4.2·10⁻⁴ relative.
pub const LAMBDA_RANGE_RATIO: f32 = 1_048_576.0;

/// What a decoder needs besides the bounding box to turn DP records into [`DpNode`]s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DpCodecParams {
    /// Maximum principal error ε (0 < ε ≤ 1), dimensionless.
    pub epsilon: f32,
    /// Maximum principal width δ (model units, > 0).
    pub delta: f32,
    /// Smallest nonzero |λ_u| the 15-bit magnitude code represents; smaller magnitudes decode
    /// as 0 (flat) or as this value.
    pub lambda_min: f32,
    /// Largest |λ_u| the code represents (values above are clamped).
    pub lambda_max: f32,
    /// Smallest explicit half extent (model units) of the 8-bit rectangle code.
    pub extent_min: f32,
    /// Largest explicit half extent (model units).
    pub extent_max: f32,
}

impl DpCodecParams {
    /// Ranges that cover `nodes` (the builder's float DPs) for the given tolerances.
    pub fn fit(nodes: &[DpNode], epsilon: f32, delta: f32) -> Self {
        let mut lambda_max = 0.0f32;
        let mut lambda_smallest = f32::INFINITY;
        let mut extent_min = f32::INFINITY;
        let mut extent_max = 0.0f32;
        for node in nodes {
            let magnitude = node.lambda_u.abs();
            if magnitude.is_finite() && magnitude > 0.0 {
                lambda_max = lambda_max.max(magnitude);
                lambda_smallest = lambda_smallest.min(magnitude);
            }
            for extent in node.half_extent {
                if extent.is_finite() && extent > 0.0 {
                    extent_min = extent_min.min(extent);
                    extent_max = extent_max.max(extent);
                }
            }
        }
        if lambda_max == 0.0 {
            lambda_max = 1.0;
            lambda_smallest = 1.0;
        }
        if extent_max == 0.0 {
            extent_max = delta.max(f32::MIN_POSITIVE);
            extent_min = extent_max;
        }
        Self {
            epsilon,
            delta,
            lambda_min: lambda_smallest.max(lambda_max / LAMBDA_RANGE_RATIO),
            lambda_max,
            extent_min,
            extent_max,
        }
    }

    /// Checks the invariants the quantizers rely on (finite, positive, ordered ranges).
    pub fn validate(&self) -> Result<(), DpCodecError> {
        let all_finite = [
            self.epsilon,
            self.delta,
            self.lambda_min,
            self.lambda_max,
            self.extent_min,
            self.extent_max,
        ]
        .iter()
        .all(|v| v.is_finite());
        let ok = all_finite
            && self.epsilon > 0.0
            && self.epsilon <= 1.0
            && self.delta > 0.0
            && self.lambda_min > 0.0
            && self.lambda_min <= self.lambda_max
            && self.extent_min > 0.0
            && self.extent_min <= self.extent_max;
        if ok {
            Ok(())
        } else {
            Err(DpCodecError::BadParams(*self))
        }
    }

    /// ε, δ, λ_min, λ_max, extent_min, extent_max as f32 little-endian.
    pub fn to_bytes(&self) -> [u8; DP_CODEC_PARAMS_BYTES] {
        let mut out = [0u8; DP_CODEC_PARAMS_BYTES];
        let values = [
            self.epsilon,
            self.delta,
            self.lambda_min,
            self.lambda_max,
            self.extent_min,
            self.extent_max,
        ];
        for (chunk, value) in out.chunks_exact_mut(4).zip(values) {
            chunk.copy_from_slice(&value.to_le_bytes());
        }
        out
    }

    /// Parses and validates [`Self::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DpCodecError> {
        if bytes.len() != DP_CODEC_PARAMS_BYTES {
            return Err(DpCodecError::WrongLength {
                expected: DP_CODEC_PARAMS_BYTES,
                got: bytes.len(),
            });
        }
        let mut values = [0f32; 6];
        for (value, chunk) in values.iter_mut().zip(bytes.chunks_exact(4)) {
            *value = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
        let [
            epsilon,
            delta,
            lambda_min,
            lambda_max,
            extent_min,
            extent_max,
        ] = values;
        let params = Self {
            epsilon,
            delta,
            lambda_min,
            lambda_max,
            extent_min,
            extent_max,
        };
        params.validate()?;
        Ok(params)
    }
}
