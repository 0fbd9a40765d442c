//! The code of a unified node's correlations (`crate::generate::unified`): each of the 6
//! normal–position correlations, then (with colour) the 9 colour–position ones, row by row, as
//! [`CORRELATION_BITS`]-bit steps of 1/15 over [−1, 1] (code 15 is exactly 0), MSB first,
//! padded with zero bits to a whole byte: 4 bytes without colour, 10 with.

use thiserror::Error;

use crate::generate::unified::UnifiedCoeffs;

/// Bits per correlation.
pub const CORRELATION_BITS: u32 = 5;
/// Codes per unit of correlation: code = round((k + 1) · STEPS), k = code / STEPS − 1.
const STEPS: f32 = 15.0;
const MAX_CODE: u32 = 30;

/// Bytes of one block.
pub const fn block_len(color: bool) -> usize {
    let values = if color { 15 } else { 6 };
    (values * CORRELATION_BITS as usize).div_ceil(8)
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum UnifiedCodeError {
    #[error("unified block is {got} bytes, expected {expected}")]
    WrongLength { expected: usize, got: usize },
    #[error("unified block holds correlation code {0}, above {MAX_CODE}")]
    CodeOutOfRange(u32),
    #[error("unified block has padding bits set")]
    Padding,
}

fn values(coeffs: &UnifiedCoeffs, color: bool) -> Vec<f32> {
    let mut v: Vec<f32> = coeffs.normal.iter().flatten().copied().collect();
    if color {
        v.extend(coeffs.color.iter().flatten());
    }
    v
}

/// The block of `coeffs` (values outside [−1, 1] clamp; NaN codes as 0).
pub fn encode_block(coeffs: &UnifiedCoeffs, color: bool, out: &mut Vec<u8>) {
    let mut acc: u128 = 0;
    let mut bits = 0u32;
    for k in values(coeffs, color) {
        let k = if k.is_nan() { 0.0 } else { k.clamp(-1.0, 1.0) };
        let code = ((k + 1.0) * STEPS).round() as u32;
        acc = (acc << CORRELATION_BITS) | u128::from(code.min(MAX_CODE));
        bits += CORRELATION_BITS;
    }
    let len = block_len(color);
    acc <<= 8 * len as u32 - bits;
    out.extend_from_slice(&acc.to_be_bytes()[16 - len..]);
}

/// Inverse of [`encode_block`] up to the 1/30 rounding.
pub fn decode_block(block: &[u8], color: bool) -> Result<UnifiedCoeffs, UnifiedCodeError> {
    let len = block_len(color);
    if block.len() != len {
        return Err(UnifiedCodeError::WrongLength {
            expected: len,
            got: block.len(),
        });
    }
    let mut wide = [0u8; 16];
    wide[16 - len..].copy_from_slice(block);
    let acc = u128::from_be_bytes(wide);
    let count = if color { 15 } else { 6 };
    let pad = 8 * len as u32 - count * CORRELATION_BITS;
    if acc & ((1u128 << pad) - 1) != 0 {
        return Err(UnifiedCodeError::Padding);
    }
    let mask = (1u128 << CORRELATION_BITS) - 1;
    let mut out = [0f32; 15];
    for (i, slot) in out.iter_mut().take(count as usize).enumerate() {
        let shift = pad + (count - 1 - i as u32) * CORRELATION_BITS;
        let code = ((acc >> shift) & mask) as u32;
        if code > MAX_CODE {
            return Err(UnifiedCodeError::CodeOutOfRange(code));
        }
        *slot = code as f32 / STEPS - 1.0;
    }
    let mut coeffs = UnifiedCoeffs::SEPARATE;
    for (i, row) in coeffs.normal.iter_mut().enumerate() {
        row.copy_from_slice(&out[3 * i..3 * i + 3]);
    }
    if color {
        for (i, row) in coeffs.color.iter_mut().enumerate() {
            row.copy_from_slice(&out[6 + 3 * i..9 + 3 * i]);
        }
    }
    Ok(coeffs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_round_trip_within_half_a_step_and_zero_is_exact() {
        let coeffs = UnifiedCoeffs {
            normal: [[0.93, -0.41, 0.0], [1.7, -1.0, 0.02]],
            color: [[0.5, -0.5, 0.25], [f32::NAN, 0.0, -0.97], [0.1, 0.2, 0.3]],
        };
        for color in [false, true] {
            let mut block = Vec::new();
            encode_block(&coeffs, color, &mut block);
            assert_eq!(block.len(), block_len(color));
            let back = decode_block(&block, color).unwrap();
            for (a, b) in values(&coeffs, color).iter().zip(values(&back, color)) {
                let want = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
                assert!((want - b).abs() <= 0.5 / STEPS + 1e-6, "{a} → {b}");
            }
            if !color {
                assert_eq!(back.color, [[0.0; 3]; 3]);
            }
        }
        let mut zero = Vec::new();
        encode_block(&UnifiedCoeffs::SEPARATE, true, &mut zero);
        assert_eq!(decode_block(&zero, true).unwrap(), UnifiedCoeffs::SEPARATE);
        assert_eq!((block_len(false), block_len(true)), (4, 10));
    }

    #[test]
    fn malformed_blocks_are_refused() {
        assert_eq!(
            decode_block(&[0; 3], false),
            Err(UnifiedCodeError::WrongLength {
                expected: 4,
                got: 3
            })
        );
        // Code 31 in the first slot.
        assert_eq!(
            decode_block(&[0xF8, 0, 0, 0], false),
            Err(UnifiedCodeError::CodeOutOfRange(31))
        );
        // The last two bits of the 4-byte block are padding.
        assert_eq!(
            decode_block(&[0, 0, 0, 1], false),
            Err(UnifiedCodeError::Padding)
        );
    }
}
