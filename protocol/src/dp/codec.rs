//! One DP record (§4.1, GUIDE §2): 13 bytes, then one 0 byte when the rectangle follows from
//! the curvatures, or two nonzero bytes (half extents along û and v̂).
//!
//! ```text
//! byte  0..6   x, y, z      u16 LE each, uniform over the model's QuantParams bounding box
//! byte  6..10  θ_u φ_u θ_v φ_v   a byte each (see dir_code)
//! byte 10..12  λ_u          u16 LE: bit 15 = sign (1 = negative), bits 0..14 = magnitude m:
//!                           m = 0 → 0; else λ_min·(λ_max/λ_min)^((m−1)/32766)
//! byte 12      ρ = λ_v/λ_u  code c ∈ 0..=254, ρ = c/127 − 1 (ρ = 0 and ±1 exact; 255 invalid)
//! byte 13      0            r_p = curvature_half_extents(λ_u, λ_v, ε, δ) of the decoded values
//!              or a, b      two nonzero bytes k: extent_min·(extent_max/extent_min)^((k−1)/254)
//! ```
//!
//! The 0 byte is written when the rectangle the decoder rebuilds is at most 0.1 % smaller and
//! at most one explicit step larger than the builder's. Because the v-extent √(2ε−ε²)/|ρ λ_u|
//! is sensitive to the 8-bit ρ, the encoder may take the neighbouring ρ code (error < 1/127
//! instead of ½/127) when that makes the rectangle follow from the curvatures.
//!
//! Explicit extents are rounded **up** to the next code, so a decoded rectangle never shrinks
//! below what the builder checked for holes. λ_u keeps its sign (the quadric S_p is convex on
//! one side of τ_p and concave on the other) and ρ keeps the sign of λ_v relative to λ_u
//! (saddles have ρ < 0), which is why ρ spans [−1, 1] and not the [0, 1] §4.1 prints.

use glam::Vec3;
use thiserror::Error;

use super::dir_code::FrameTables;
use super::node::{DpNode, curvature_half_extents};
use super::params::DpCodecParams;
use crate::quant::QuantParams;

/// The fixed part of a record.
pub const DP_CORE_BYTES: usize = 13;
/// Shortest record (rectangle from curvatures).
pub const DP_MIN_RECORD_BYTES: usize = 14;
/// Longest record (explicit rectangle).
pub const DP_MAX_RECORD_BYTES: usize = 15;

const LAMBDA_MAG_MAX: u16 = 0x7fff;
const RHO_CODE_MAX: u8 = 254;
/// Relative shortfall under which a rectangle still counts as "following from the curvatures".
const CURVATURE_RECT_SHORTFALL: f32 = 1e-3;

#[derive(Clone, Debug, Error, PartialEq)]
pub enum DpCodecError {
    #[error("DP record is truncated: needs {needed} bytes, {got} left")]
    Truncated { needed: usize, got: usize },
    #[error("expected {expected} bytes, got {got}")]
    WrongLength { expected: usize, got: usize },
    #[error("ρ code 255 is not valid")]
    BadRho,
    #[error("explicit rectangle has a zero height byte")]
    BadRectangle,
    #[error("DP codec parameters are out of range: {0:?}")]
    BadParams(DpCodecParams),
    #[error("bounding box is not finite or has min > max")]
    BadBox,
    #[error("DP node has a non-finite or negative field")]
    NonFiniteNode,
    #[error("colour group is malformed: {0}")]
    BadGroup(&'static str),
}

/// Quantizers shared by the encoder and decoder.
#[derive(Clone, Debug)]
struct Scales {
    quant: QuantParams,
    params: DpCodecParams,
    /// ln(λ_max/λ_min) / 32766.
    lambda_step: f32,
    /// ln(extent_max/extent_min) / 254.
    extent_step: f32,
}

impl Scales {
    fn new(quant: &QuantParams, params: &DpCodecParams) -> Result<Self, DpCodecError> {
        params.validate()?;
        let box_ok = quant
            .bbox_min
            .iter()
            .chain(&quant.bbox_max)
            .all(|v| v.is_finite())
            && (0..3).all(|i| quant.bbox_min[i] <= quant.bbox_max[i]);
        if !box_ok {
            return Err(DpCodecError::BadBox);
        }
        Ok(Self {
            quant: *quant,
            params: *params,
            lambda_step: (params.lambda_max / params.lambda_min).ln()
                / f32::from(LAMBDA_MAG_MAX - 1),
            extent_step: (params.extent_max / params.extent_min).ln() / 254.0,
        })
    }

    fn lambda_from_code(&self, code: u16) -> f32 {
        let magnitude = code & LAMBDA_MAG_MAX;
        if magnitude == 0 {
            return 0.0;
        }
        let value = self.params.lambda_min * (self.lambda_step * f32::from(magnitude - 1)).exp();
        if code & 0x8000 != 0 { -value } else { value }
    }

    fn lambda_code(&self, lambda: f32) -> u16 {
        let magnitude = lambda.abs();
        let sign = if lambda < 0.0 { 0x8000 } else { 0 };
        if magnitude < 0.5 * self.params.lambda_min {
            return 0;
        }
        let steps = if self.lambda_step > 0.0 {
            ((magnitude / self.params.lambda_min).ln() / self.lambda_step).round()
        } else {
            0.0
        };
        sign | (steps.clamp(0.0, f32::from(LAMBDA_MAG_MAX - 1)) as u16 + 1)
    }

    fn extent_from_code(&self, code: u8) -> f32 {
        self.params.extent_min * (self.extent_step * f32::from(code.saturating_sub(1))).exp()
    }

    /// Smallest code whose extent is ≥ `extent` (clamped to the range).
    fn extent_code(&self, extent: f32) -> u8 {
        if self.extent_step <= 0.0 || extent <= self.params.extent_min {
            return 1;
        }
        let steps = ((extent / self.params.extent_min).ln() / self.extent_step - 1e-4).ceil();
        let mut code = steps.clamp(0.0, 254.0) as u8 + 1;
        // exp/ln rounding: step up once more if the decoded value would still be short.
        if code < 255 && self.extent_from_code(code) < extent {
            code += 1;
        }
        code
    }

    /// Whether the extent the decoder rebuilds from the curvatures may stand for `have`: at
    /// most 0.1 % smaller and no larger than the explicit code would round it up to.
    fn acceptable_implied(&self, have: f32, implied: f32) -> bool {
        implied >= have * (1.0 - CURVATURE_RECT_SHORTFALL)
            && implied <= have * self.extent_step.exp().max(1.0 + CURVATURE_RECT_SHORTFALL)
    }

    fn position_code(&self, value: f32, axis: usize) -> u16 {
        let (lo, hi) = (self.quant.bbox_min[axis], self.quant.bbox_max[axis]);
        if hi <= lo {
            return 0;
        }
        ((value - lo) / (hi - lo) * 65535.0)
            .round()
            .clamp(0.0, 65535.0) as u16
    }

    fn position_from_code(&self, code: u16, axis: usize) -> f32 {
        let (lo, hi) = (self.quant.bbox_min[axis], self.quant.bbox_max[axis]);
        lo + (hi - lo) * (f32::from(code) / 65535.0)
    }
}

/// Encodes the float DPs of one model.
#[derive(Clone, Debug)]
pub struct DpEncoder {
    scales: Scales,
    tables: FrameTables,
}

impl DpEncoder {
    pub fn new(quant: &QuantParams, params: &DpCodecParams) -> Result<Self, DpCodecError> {
        Ok(Self {
            scales: Scales::new(quant, params)?,
            tables: FrameTables::new(),
        })
    }

    /// Appends the record of `node` (14 or 15 bytes) to `out`; returns its length.
    pub fn encode(&self, node: &DpNode, out: &mut Vec<u8>) -> Result<usize, DpCodecError> {
        let finite = node.position.is_finite()
            && node.dir_u.is_finite()
            && node.dir_v.is_finite()
            && node.lambda_u.is_finite()
            && node.lambda_v.is_finite()
            && node.half_extent.iter().all(|e| e.is_finite() && *e >= 0.0);
        if !finite {
            return Err(DpCodecError::NonFiniteNode);
        }
        let s = &self.scales;
        let start = out.len();
        for axis in 0..3 {
            out.extend_from_slice(&s.position_code(node.position[axis], axis).to_le_bytes());
        }
        let dir_u = node.dir_u.normalize_or_zero();
        let dir_v = (node.dir_v - dir_u * dir_u.dot(node.dir_v)).normalize_or_zero();
        out.extend_from_slice(&self.tables.encode(dir_u, dir_v));
        let lambda_code = s.lambda_code(node.lambda_u);
        out.extend_from_slice(&lambda_code.to_le_bytes());
        // ρ: the nearest code, or its neighbour when only that one lets the rectangle follow
        // from the decoded curvatures (one byte instead of two, ρ off by < 1/127).
        let lambda_u = s.lambda_from_code(lambda_code);
        let rho_scaled = (node.rho() + 1.0) * 127.0;
        let nearest = rho_scaled.round().clamp(0.0, f32::from(RHO_CODE_MAX)) as u8;
        let other = if rho_scaled >= f32::from(nearest) {
            nearest.saturating_add(1)
        } else {
            nearest.saturating_sub(1)
        };
        let other = other.min(RHO_CODE_MAX);
        let implied_ok = |rho_code: u8| {
            let lambda_v = rho_from_code(rho_code) * lambda_u;
            let implied =
                curvature_half_extents(lambda_u, lambda_v, s.params.epsilon, s.params.delta);
            (0..2).all(|axis| s.acceptable_implied(node.half_extent[axis], implied[axis]))
        };
        if implied_ok(nearest) || !implied_ok(other) {
            out.push(nearest);
        } else {
            out.push(other);
        }
        if implied_ok(out[start + 12]) {
            out.push(0);
        } else {
            out.push(s.extent_code(node.half_extent[0]));
            out.push(s.extent_code(node.half_extent[1]));
        }
        Ok(out.len() - start)
    }
}

fn rho_from_code(code: u8) -> f32 {
    f32::from(code) / 127.0 - 1.0
}

/// Length of the record that starts `bytes`, from its 14th byte.
pub fn record_len(bytes: &[u8]) -> Result<usize, DpCodecError> {
    match bytes.get(DP_CORE_BYTES) {
        None => Err(DpCodecError::Truncated {
            needed: DP_MIN_RECORD_BYTES,
            got: bytes.len(),
        }),
        Some(0) => Ok(DP_MIN_RECORD_BYTES),
        Some(_) => Ok(DP_MAX_RECORD_BYTES),
    }
}

/// Decodes DP records through sin/cos tables.
#[derive(Clone, Debug)]
pub struct DpDecoder {
    scales: Scales,
    tables: FrameTables,
}

impl DpDecoder {
    pub fn new(quant: &QuantParams, params: &DpCodecParams) -> Result<Self, DpCodecError> {
        Ok(Self {
            scales: Scales::new(quant, params)?,
            tables: FrameTables::new(),
        })
    }

    /// Decodes the record at the start of `bytes`; returns the node and the bytes it used.
    pub fn decode(&self, bytes: &[u8]) -> Result<(DpNode, usize), DpCodecError> {
        let len = record_len(bytes)?;
        let record = bytes.get(..len).ok_or(DpCodecError::Truncated {
            needed: len,
            got: bytes.len(),
        })?;
        let s = &self.scales;
        let u16_at = |i: usize| u16::from_le_bytes([record[i], record[i + 1]]);
        let position = Vec3::new(
            s.position_from_code(u16_at(0), 0),
            s.position_from_code(u16_at(2), 1),
            s.position_from_code(u16_at(4), 2),
        );
        let (dir_u, dir_v) = self
            .tables
            .decode([record[6], record[7], record[8], record[9]]);
        let lambda_u = s.lambda_from_code(u16_at(10));
        if record[12] > RHO_CODE_MAX {
            return Err(DpCodecError::BadRho);
        }
        let lambda_v = rho_from_code(record[12]) * lambda_u;
        let half_extent = if record[13] == 0 {
            curvature_half_extents(lambda_u, lambda_v, s.params.epsilon, s.params.delta)
        } else if record[14] == 0 {
            return Err(DpCodecError::BadRectangle);
        } else {
            [
                s.extent_from_code(record[13]),
                s.extent_from_code(record[14]),
            ]
        };
        Ok((
            DpNode {
                position,
                dir_u,
                dir_v,
                lambda_u,
                lambda_v,
                half_extent,
            },
            len,
        ))
    }
}
