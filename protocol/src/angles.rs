//! Scalar angle quantizers and their sin/cos lookup tables (thesis §4.2.2).
//!
//! Two kinds of angle occur in the node codes:
//!
//! * **Polar** angles θ ∈ [0, π] (the elevation of a frame's third axis). The `2^b` codes are
//!   grid points that include both ends, `θ_k = k·π/(2^b − 1)`, so the poles ±ẑ are represented
//!   exactly. Encoding rounds to the nearest grid point: the error is at most half a step,
//!   `π / (2·(2^b − 1))`.
//! * **Periodic** angles on a circle of some period P (φ over 2π, ψ over π). The `2^b` codes are
//!   `a_k = k·P/2^b` and encoding rounds to the nearest one, wrapping around; the error is at
//!   most `P / 2^(b+1)`. On a circle this is the same as reconstructing at cell centres of cells
//!   shifted by half a step.
//!
//! Decoders never evaluate trigonometry: a [`SinCosLut`] holds sin/cos of every code of one bit
//! width, computed once in f64 and rounded to f32.

use std::f64::consts::PI;

/// Uniform quantizer of one angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AngleQuantizer {
    /// θ ∈ [0, π], `bits` wide, both ends exact.
    Polar { bits: u8 },
    /// An angle modulo `period_over_pi · π`, `bits` wide (period 2π → 2, π → 1).
    Periodic { bits: u8, period_over_pi: u8 },
}

impl AngleQuantizer {
    pub const fn polar(bits: u8) -> Self {
        Self::Polar { bits }
    }

    /// A full-turn angle (φ).
    pub const fn full_turn(bits: u8) -> Self {
        Self::Periodic {
            bits,
            period_over_pi: 2,
        }
    }

    /// A half-turn angle (ψ, whose axis is only defined up to sign).
    pub const fn half_turn(bits: u8) -> Self {
        Self::Periodic {
            bits,
            period_over_pi: 1,
        }
    }

    pub const fn bits(self) -> u8 {
        match self {
            Self::Polar { bits } | Self::Periodic { bits, .. } => bits,
        }
    }

    /// Number of codes, `2^bits`.
    pub const fn levels(self) -> u32 {
        1u32 << self.bits()
    }

    /// Radians between neighbouring codes.
    pub fn step_rad(self) -> f64 {
        match self {
            Self::Polar { bits } => PI / f64::from((1u32 << bits) - 1),
            Self::Periodic {
                bits,
                period_over_pi,
            } => f64::from(period_over_pi) * PI / f64::from(1u32 << bits),
        }
    }

    /// Worst-case encoding error of an in-range angle: half a step.
    pub fn max_error_rad(self) -> f64 {
        0.5 * self.step_rad()
    }

    /// Code of the nearest grid angle. Polar angles are clamped into [0, π]; periodic ones
    /// wrap. NaN encodes as 0 (a saturating cast), never a panic.
    pub fn encode(self, angle_rad: f64) -> u32 {
        let scaled = angle_rad / self.step_rad();
        match self {
            Self::Polar { .. } => {
                let max = f64::from(self.levels() - 1);
                scaled.round().clamp(0.0, max) as u32
            }
            Self::Periodic { .. } => {
                let levels = f64::from(self.levels());
                // rem_euclid keeps negatives on the circle; the second wrap folds a value that
                // rounded up to `levels` back onto code 0.
                (scaled.round().rem_euclid(levels) as u32) % self.levels()
            }
        }
    }

    /// The grid angle of `code` (only the low `bits` bits are used).
    pub fn decode(self, code: u32) -> f64 {
        f64::from(code & (self.levels() - 1)) * self.step_rad()
    }
}

/// sin and cos of every code of one [`AngleQuantizer`].
#[derive(Clone, Debug, PartialEq)]
pub struct SinCosLut {
    quantizer: AngleQuantizer,
    sin: Box<[f32]>,
    cos: Box<[f32]>,
}

impl SinCosLut {
    pub fn new(quantizer: AngleQuantizer) -> Self {
        let (sin, cos): (Vec<f32>, Vec<f32>) = (0..quantizer.levels())
            .map(|code| {
                let (s, c) = quantizer.decode(code).sin_cos();
                (s as f32, c as f32)
            })
            .unzip();
        Self {
            quantizer,
            sin: sin.into(),
            cos: cos.into(),
        }
    }

    pub fn quantizer(&self) -> AngleQuantizer {
        self.quantizer
    }

    /// `(sin, cos)` of the angle of `code`; bits above the code width are ignored, so any
    /// `u32` is safe to pass.
    #[inline]
    pub fn sin_cos(&self, code: u32) -> (f32, f32) {
        let i = (code & (self.quantizer.levels() - 1)) as usize;
        match (self.sin.get(i), self.cos.get(i)) {
            (Some(&s), Some(&c)) => (s, c),
            // Unreachable: both tables have `levels()` entries and `i` is masked below that.
            _ => (0.0, 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polar_grid_includes_both_poles() {
        let q = AngleQuantizer::polar(8);
        assert_eq!(q.encode(0.0), 0);
        assert_eq!(q.encode(PI), 255);
        assert_eq!(q.decode(255), PI);
        assert_eq!(q.encode(-1.0), 0);
        assert_eq!(q.encode(4.0), 255);
        assert_eq!(q.encode(f64::NAN), 0);
    }

    #[test]
    fn periodic_wraps_and_rounds_to_nearest() {
        let q = AngleQuantizer::full_turn(10);
        assert_eq!(q.encode(2.0 * PI - 1e-9), 0);
        assert_eq!(q.encode(-q.step_rad()), 1023);
        assert_eq!(q.encode(2.6 * q.step_rad()), 3);
        let half = AngleQuantizer::half_turn(6);
        assert_eq!(half.encode(PI), 0);
        assert_eq!(half.encode(PI + 5.0 * half.step_rad()), 5);
    }

    #[test]
    fn error_never_exceeds_half_a_step() {
        for q in [
            AngleQuantizer::polar(8),
            AngleQuantizer::full_turn(10),
            AngleQuantizer::half_turn(6),
        ] {
            let period = match q {
                AngleQuantizer::Polar { .. } => None,
                AngleQuantizer::Periodic { period_over_pi, .. } => {
                    Some(f64::from(period_over_pi) * PI)
                }
            };
            for i in 0..10_000 {
                let a = f64::from(i) / 10_000.0 * period.unwrap_or(PI);
                let mut err = (q.decode(q.encode(a)) - a).abs();
                if let Some(p) = period {
                    err = err.min(p - err);
                }
                assert!(
                    err <= q.max_error_rad() + 1e-12,
                    "{q:?} angle {a} err {err}"
                );
            }
        }
    }

    #[test]
    fn lut_matches_trig_and_masks_codes() {
        let lut = SinCosLut::new(AngleQuantizer::full_turn(10));
        let q = lut.quantizer();
        for code in [0, 1, 255, 511, 1023] {
            let (s, c) = lut.sin_cos(code);
            assert!((f64::from(s) - q.decode(code).sin()).abs() < 1e-7);
            assert!((f64::from(c) - q.decode(code).cos()).abs() < 1e-7);
        }
        assert_eq!(lut.sin_cos(1024 + 7), lut.sin_cos(7));
    }
}
