//! The 32-bit code of μ_p (thesis §4.2.2): 10-11-11 bits over the model's bounding box, the 10
//! bits on the box's shortest axis (ties: the lowest axis index).
//!
//! Each axis of extent `e` with `b` bits is cut into `2^b` equal cells of `e / 2^b`; a position
//! encodes as the index of the cell it falls in (clamped to the box) and decodes to that cell's
//! centre. Inside the box the error on an axis is therefore at most half a cell, and the error
//! vector at most half a cell diagonal ([`max_position_error`]). An axis of zero (or non-finite)
//! extent has zero-size cells: everything encodes to 0 and decodes to the box minimum, no
//! division by zero happens.
//!
//! Packing: x, y, z fields in axis order, MSB-first, each with its own width, so the 10-bit
//! field sits at the shortest axis' place.

use glam::Vec3;

use crate::quant::QuantParams;

/// Bits of the whole μ_p code.
pub const POSITION_BITS: u32 = 32;

/// Bits per axis of `quant`'s box: 10 on the shortest axis, 11 on the others.
pub fn position_bits(quant: &QuantParams) -> [u8; 3] {
    let extents = axis_extents(quant);
    let mut shortest = 0;
    for axis in 1..3 {
        if extents[axis] < extents[shortest] {
            shortest = axis;
        }
    }
    let mut bits = [11; 3];
    bits[shortest] = 10;
    bits
}

/// Worst-case distance between a position inside the box and its decoded position: half the
/// cell diagonal, plus an allowance of 4 f32 ulps of the largest coordinate per axis for the
/// f32 arithmetic of decoding.
pub fn max_position_error(quant: &QuantParams) -> f32 {
    let q = PositionQuantizer::new(quant);
    let half_diagonal = 0.5 * Vec3::from(q.cell_size).length();
    let largest = Vec3::from(quant.bbox_min)
        .abs()
        .max(Vec3::from(quant.bbox_max).abs())
        .max_element();
    let rounding = 3f32.sqrt() * 4.0 * f32::EPSILON * largest;
    half_diagonal + rounding
}

/// Extent per axis; negative or non-finite extents count as 0.
fn axis_extents(quant: &QuantParams) -> [f32; 3] {
    std::array::from_fn(|axis| {
        let e = quant.bbox_max[axis] - quant.bbox_min[axis];
        if e.is_finite() && e > 0.0 { e } else { 0.0 }
    })
}

/// Encoder/decoder of μ_p for one model's box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionQuantizer {
    bbox_min: [f32; 3],
    bits: [u8; 3],
    /// Cell size per axis (0 on a degenerate axis).
    cell_size: [f32; 3],
}

impl PositionQuantizer {
    pub fn new(quant: &QuantParams) -> Self {
        let bits = position_bits(quant);
        let extents = axis_extents(quant);
        let cell_size = std::array::from_fn(|axis| extents[axis] / (1u32 << bits[axis]) as f32);
        Self {
            bbox_min: quant.bbox_min,
            bits,
            cell_size,
        }
    }

    pub fn bits(&self) -> [u8; 3] {
        self.bits
    }

    pub fn cell_size(&self) -> [f32; 3] {
        self.cell_size
    }

    /// Cell indices of `p` (clamped into the box; NaN gives cell 0).
    pub fn encode(&self, p: Vec3) -> [u32; 3] {
        std::array::from_fn(|axis| {
            let cell = f64::from(self.cell_size[axis]);
            if cell <= 0.0 {
                return 0;
            }
            let max_index = f64::from((1u32 << self.bits[axis]) - 1);
            let t = (f64::from(p[axis]) - f64::from(self.bbox_min[axis])) / cell;
            t.floor().clamp(0.0, max_index) as u32
        })
    }

    /// Centre of the cell `q` (bits above each width are ignored).
    #[inline]
    pub fn decode(&self, q: [u32; 3]) -> Vec3 {
        Vec3::from_array(std::array::from_fn(|axis| {
            let index = q[axis] & ((1u32 << self.bits[axis]) - 1);
            self.bbox_min[axis] + (index as f32 + 0.5) * self.cell_size[axis]
        }))
    }

    /// x | y | z, MSB-first, into 32 bits.
    pub fn pack(&self, q: [u32; 3]) -> u32 {
        let [bx, by, bz] = self.bits.map(u32::from);
        let mask = |v: u32, w: u32| v & ((1u32 << w) - 1);
        (mask(q[0], bx) << (by + bz)) | (mask(q[1], by) << bz) | mask(q[2], bz)
    }

    pub fn unpack(&self, packed: u32) -> [u32; 3] {
        let [bx, by, bz] = self.bits.map(u32::from);
        let field = |shift: u32, w: u32| (packed >> shift) & ((1u32 << w) - 1);
        [field(by + bz, bx), field(bz, by), field(0, bz)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(min: [f32; 3], max: [f32; 3]) -> QuantParams {
        QuantParams {
            offset: [0.0; 3],
            bbox_min: min,
            bbox_max: max,
        }
    }

    #[test]
    fn ten_bits_go_to_the_shortest_axis() {
        assert_eq!(
            position_bits(&params([0.0; 3], [4.0, 1.0, 2.0])),
            [11, 10, 11]
        );
        assert_eq!(
            position_bits(&params([0.0; 3], [1.0, 1.0, 1.0])),
            [10, 11, 11]
        );
        assert_eq!(
            position_bits(&params([0.0; 3], [3.0, 2.0, 0.5])),
            [11, 11, 10]
        );
    }

    #[test]
    fn cell_centres_and_clamping() {
        let q = PositionQuantizer::new(&params([0.0; 3], [1.0, 2.0, 2.0]));
        assert_eq!(q.bits(), [10, 11, 11]);
        assert_eq!(q.encode(Vec3::new(0.0, 0.0, 0.0)), [0, 0, 0]);
        assert_eq!(q.encode(Vec3::new(1.0, 2.0, 2.0)), [1023, 2047, 2047]);
        assert_eq!(q.encode(Vec3::new(-5.0, 9.0, f32::NAN)), [0, 2047, 0]);
        assert_eq!(
            q.decode([0, 0, 0]),
            Vec3::new(0.5 / 1024.0, 1.0 / 2048.0, 1.0 / 2048.0)
        );
    }

    #[test]
    fn degenerate_box_decodes_to_its_minimum() {
        let quant = params([1.0, 2.0, 3.0], [1.0, 5.0, 3.0]);
        let q = PositionQuantizer::new(&quant);
        let p = Vec3::new(1.0, 4.0, 3.0);
        let d = q.decode(q.encode(p));
        assert_eq!((d.x, d.z), (1.0, 3.0));
        assert!((d - p).length() <= max_position_error(&quant));
        assert!(max_position_error(&quant).is_finite());
    }

    #[test]
    fn pack_places_fields_in_axis_order() {
        let q = PositionQuantizer::new(&params([0.0; 3], [4.0, 1.0, 2.0]));
        let packed = q.pack([1, 2, 3]);
        assert_eq!(packed, (1 << 21) | (2 << 11) | 3);
        assert_eq!(q.unpack(packed), [1, 2, 3]);
        assert_eq!(q.unpack(u32::MAX), [2047, 1023, 2047]);
    }
}
