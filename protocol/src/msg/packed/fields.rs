//! The statistical node record seen as its bit fields (the layout of `crate::sp::codec`), so a
//! packed Update can code each field as a small residual against a prediction: a child against
//! its parent when the parent's record travels in the same Update, the second child against the
//! first, otherwise against the previous split's first child (ascending ids keep neighbours
//! together); the mean normal against the record's own position frame. The transform is
//! exact: every record comes back bit for bit.

use super::PackError;

/// Field widths of the 13-byte spatial part after the μ_p fields: f_p θ φ ψ, f_n θ φ ψ, σ_p and
/// σ_n classes.
const SPATIAL_TAIL: [u8; 8] = [8, 10, 6, 8, 10, 6, 12, 12];
/// The 4 colour bytes: f_c θ φ ψ, σ_c class, R G B.
const COLOR: [u8; 7] = [4, 3, 3, 6, 5, 6, 5];
/// Field indices of f_p θ, φ and f_n θ, φ (same widths).
const F_P_THETA: usize = 3;
const F_P_PHI: usize = 4;
const F_N_THETA: usize = 6;
const F_N_PHI: usize = 7;
/// Most fields of one record.
pub(super) const MAX_FIELDS: usize = 3 + SPATIAL_TAIL.len() + COLOR.len();

/// The bit layout of one statistical record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct FieldLayout {
    widths: Vec<u8>,
    /// Bit offset of each field from the record's first (most significant) bit.
    offsets: Vec<u16>,
    record_len: usize,
}

/// The longest record the field reader takes: 16 bytes in one integer, 8 in another.
const MAX_RECORD_BYTES: usize = 24;

pub(super) type Fields = [u32; MAX_FIELDS];

impl FieldLayout {
    /// `position_bits`: the μ_p widths per axis (10 or 11 each, 32 in all).
    pub fn statistical(position_bits: [u8; 3], color: bool) -> Result<Self, PackError> {
        if position_bits.iter().map(|&b| u32::from(b)).sum::<u32>() != 32
            || position_bits.iter().any(|&b| b == 0 || b > 30)
        {
            return Err(PackError::BadLayout);
        }
        let mut widths: Vec<u8> = position_bits.to_vec();
        widths.extend_from_slice(&SPATIAL_TAIL);
        if color {
            widths.extend_from_slice(&COLOR);
        }
        let offsets = widths
            .iter()
            .scan(0u16, |bit, &w| {
                let at = *bit;
                *bit += u16::from(w);
                Some(at)
            })
            .collect();
        let bits: usize = widths.iter().map(|&w| usize::from(w)).sum();
        if bits / 8 > MAX_RECORD_BYTES {
            return Err(PackError::BadLayout);
        }
        Ok(FieldLayout {
            widths,
            offsets,
            record_len: bits / 8,
        })
    }

    pub fn record_len(&self) -> usize {
        self.record_len
    }

    pub fn len(&self) -> usize {
        self.widths.len()
    }

    #[cfg(test)]
    pub fn width(&self, field: usize) -> u8 {
        self.widths[field]
    }

    /// The fields of a record of exactly `record_len()` bytes, MSB-first. The record is read
    /// once into two big-endian integers (bits 0..128 and 128..192), and each field is shifted
    /// out of them: no per-bit loop, and no byte-wise copy read back as a word.
    pub fn split(&self, record: &[u8]) -> Fields {
        let record = &record[..record.len().min(self.record_len)];
        let hi = load_be(record);
        let ext = (load_be(record.get(16..).unwrap_or(&[])) >> 64) as u64;
        let mut out = [0u32; MAX_FIELDS];
        for (i, (&w, &at)) in self.widths.iter().zip(&self.offsets).enumerate() {
            let at = u32::from(at);
            // Bits at..at + 64 of the record.
            let window = if at <= 64 {
                (hi << at >> 64) as u64
            } else if at < 128 {
                ((hi << at) >> 64) as u64 | (ext >> (128 - at))
            } else {
                ext << (at - 128)
            };
            out[i] = (window >> (64 - u32::from(w))) as u32;
        }
        out
    }

    /// Inverse of [`Self::split`]; appends `record_len()` bytes. Bits of a field value above
    /// its width are dropped.
    pub fn join(&self, fields: &Fields, out: &mut Vec<u8>) {
        let (mut hi, mut ext) = (0u128, 0u64);
        for (i, (&w, &at)) in self.widths.iter().zip(&self.offsets).enumerate() {
            let (at, w) = (u32::from(at), u32::from(w));
            let value = u64::from(fields[i]) & ((1u64 << w) - 1);
            if at + w <= 128 {
                hi |= u128::from(value) << (128 - at - w);
            } else if at >= 128 {
                ext |= value << (64 - (at - 128) - w);
            } else {
                let low_bits = at + w - 128;
                hi |= u128::from(value >> low_bits);
                ext |= value << (64 - low_bits);
            }
        }
        let head = self.record_len.min(16);
        out.extend_from_slice(&hi.to_be_bytes()[..head]);
        out.extend_from_slice(&ext.to_be_bytes()[..self.record_len - head]);
    }

    /// `value − prediction` modulo the field width, as a zigzag code of the nearest signed
    /// residual (so a wrap-around angle costs as little as a small step).
    pub fn residual(&self, field: usize, value: u32, prediction: u32) -> u32 {
        let w = u32::from(self.widths[field]);
        let mask = (1u64 << w) - 1;
        let r = (u64::from(value).wrapping_sub(u64::from(prediction))) & mask;
        let signed = if r >> (w - 1) == 1 {
            r as i64 - (1i64 << w)
        } else {
            r as i64
        };
        ((signed << 1) ^ (signed >> 63)) as u32
    }

    /// Inverse of [`Self::residual`]; any code gives a value inside the field.
    pub fn apply(&self, field: usize, code: u32, prediction: u32) -> u32 {
        let w = u32::from(self.widths[field]);
        let mask = (1u64 << w) - 1;
        let signed = (i64::from(code >> 1)) ^ -(i64::from(code & 1));
        ((i64::from(prediction) + signed) as u64 & mask) as u32
    }

    /// Bytes one residual of `field` takes in its planes.
    pub fn residual_bytes(&self, field: usize) -> usize {
        usize::from(self.widths[field]).div_ceil(8)
    }

    /// The prediction of `field` once the record's earlier fields are known: the mean normal's
    /// polar angles (f_n³: θ, φ) are predicted by the same record's f_p³ (the position PCA's
    /// flattest axis, which the builder orients along the normals), which tells them better
    /// than the parent's normal does.
    pub fn refine_prediction(field: usize, record_so_far: &Fields, prediction: u32) -> u32 {
        match field {
            F_N_THETA => record_so_far[F_P_THETA],
            F_N_PHI => record_so_far[F_P_PHI],
            _ => prediction,
        }
    }

    /// Prediction of a first child's (or lone record's) fields.
    pub fn predict_first(parent: Option<&Fields>, previous_first: &Fields) -> Fields {
        *parent.unwrap_or(previous_first)
    }

    /// Prediction of a second child's fields from its parent and first sibling: μ_p is the
    /// parent's mean reflected through the first child (2-means halves hold similar counts),
    /// the rest equals the first child.
    pub fn predict_second(&self, parent: Option<&Fields>, first: &Fields) -> Fields {
        let mut p = *first;
        if let Some(parent) = parent {
            for axis in 0..3 {
                let max = (1i64 << self.widths[axis]) - 1;
                let reflected = 2 * i64::from(parent[axis]) - i64::from(first[axis]);
                p[axis] = reflected.clamp(0, max) as u32;
            }
        }
        p
    }
}

/// Up to the first 16 bytes of `bytes` as a big-endian integer, left-aligned (missing bytes
/// are zero).
fn load_be(bytes: &[u8]) -> u128 {
    if let Some(Ok(word)) = bytes.get(..16).map(<[u8; 16]>::try_from) {
        return u128::from_be_bytes(word);
    }
    let mut word = [0u8; 16];
    word[..bytes.len()].copy_from_slice(bytes);
    u128::from_be_bytes(word)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_and_join_are_exact() {
        for color in [false, true] {
            let layout = FieldLayout::statistical([11, 10, 11], color).expect("layout");
            let mut state = 7u64;
            for _ in 0..200 {
                let record: Vec<u8> = (0..layout.record_len())
                    .map(|_| {
                        state = crate::msg::splitmix64(state);
                        state as u8
                    })
                    .collect();
                let fields = layout.split(&record);
                let mut back = Vec::new();
                layout.join(&fields, &mut back);
                assert_eq!(back, record);
            }
        }
    }

    #[test]
    fn every_bit_lands_in_its_field_msb_first() {
        for color in [false, true] {
            let layout = FieldLayout::statistical([10, 11, 11], color).expect("layout");
            let bits = layout.record_len() * 8;
            for k in 0..bits {
                let mut record = vec![0u8; layout.record_len()];
                record[k / 8] = 0x80 >> (k % 8);
                let fields = layout.split(&record);
                let mut start = 0;
                for (field, &value) in fields.iter().enumerate().take(layout.len()) {
                    let w = usize::from(layout.width(field));
                    let expected = if (start..start + w).contains(&k) {
                        1u32 << (start + w - 1 - k)
                    } else {
                        0
                    };
                    assert_eq!(value, expected, "bit {k}, field {field}");
                    start += w;
                }
                let mut back = Vec::new();
                layout.join(&fields, &mut back);
                assert_eq!(back, record, "bit {k}");
            }
        }
    }

    #[test]
    fn residuals_invert_for_every_width() {
        let layout = FieldLayout::statistical([10, 11, 11], true).expect("layout");
        for field in 0..layout.len() {
            let max = (1u32 << layout.width(field)) - 1;
            for (v, p) in [(0, 0), (max, 0), (0, max), (3, 5), (max / 2, max / 2 + 1)] {
                let code = layout.residual(field, v, p);
                assert!(
                    code <= max,
                    "field {field}: code {code} wider than the field"
                );
                assert_eq!(layout.apply(field, code, p), v, "field {field}");
            }
        }
        // Wrap-around: one step past the top is a residual of 1 (zigzag 2).
        assert_eq!(layout.residual(3, 0, 255), 2);
    }

    #[test]
    fn impossible_layouts_are_refused() {
        assert_eq!(
            FieldLayout::statistical([11, 11, 11], false),
            Err(PackError::BadLayout)
        );
        assert_eq!(
            FieldLayout::statistical([0, 16, 16], false),
            Err(PackError::BadLayout)
        );
    }
}
