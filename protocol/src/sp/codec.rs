//! The 13-byte (+4 colour) record of a statistical point node (thesis §4.2, Fig. 4.2(a)).
//!
//! Layout: the 104 bits of the spatial part are one big-endian integer, fields MSB-first:
//!
//! | bits    | field        | code                                                        |
//! |---------|--------------|-------------------------------------------------------------|
//! | 103–72  | μ_p (32)     | [`PositionQuantizer`]: x, y, z cells, 10 bits on the shortest box axis, 11 on the others |
//! | 71–48   | f_p (24)     | [`FrameCodec`] θ 8 · φ 10 · ψ 6                              |
//! | 47–24   | f_n (24)     | same scheme for `frame_n` (f_n³ = mean normal)               |
//! | 23–12   | σ_p class (12) | index into `codebooks.sigma_p`                             |
//! | 11–0    | σ_n class (12) | index into `codebooks.sigma_n`                             |
//!
//! With colour, 4 more bytes follow, one big-endian u32, fields MSB-first: f_c 10 bits (θ 4 ·
//! φ 3 · ψ 3), σ_c class 6 bits, μ_c 16 bits as RGB 5-6-5. Colour channels round to the nearest
//! of `2^b` levels spanning [0, 1] *with* both ends (`q = round(c·(2^b − 1))`), so black and
//! white are exact; the error is at most `0.5 / (2^b − 1)` per channel.
//!
//! A decoded σ is the class centre (the codebook entry), never the node's own σ.

use glam::{Vec2, Vec3};
use thiserror::Error;

use super::classify::LogNearest;
use super::frame_code::{FrameBits, FrameCodec};
use super::position_code::PositionQuantizer;
use super::{SpColor, SpNode};
use crate::codebook::{MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES};
use crate::point_count::GAMMA;
use crate::quant::ModelCodec;
use crate::view::NodeBounds;

pub const SP_NODE_BYTES: usize = 13;
pub const SP_COLOR_BYTES: usize = 4;

/// Colour bits per channel, R-G-B.
pub const COLOR_CHANNEL_BITS: [u8; 3] = [5, 6, 5];

/// Codebook indices of one node's σ_p, σ_n, σ_c.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SigmaClassIds {
    pub p: u16,
    pub n: u16,
    pub c: u8,
}

#[derive(Debug, Error, PartialEq)]
pub enum CodecError {
    #[error("node record is {got} bytes, expected {expected}")]
    WrongLength { expected: usize, got: usize },
    #[error("{field} class {index} is outside the codebook of {len} entries")]
    ClassOutOfRange {
        field: &'static str,
        index: u32,
        len: usize,
    },
}

fn record_len(has_color: bool) -> usize {
    SP_NODE_BYTES + if has_color { SP_COLOR_BYTES } else { 0 }
}

fn quantize_channel(value: f32, bits: u8) -> u32 {
    let max = ((1u32 << bits) - 1) as f32;
    // NaN clamps to NaN and then casts to 0.
    (value.clamp(0.0, 1.0) * max).round() as u32
}

fn channel_value(code: u32, bits: u8) -> f32 {
    let max = (1u32 << bits) - 1;
    (code & max) as f32 / max as f32
}

/// Encodes float nodes of one model into 13/17-byte records.
#[derive(Clone, Debug)]
pub struct SpEncoder {
    position: PositionQuantizer,
    frame: FrameCodec,
    color_frame: FrameCodec,
    sigma_p: LogNearest<3>,
    sigma_n: LogNearest<2>,
    sigma_c: LogNearest<3>,
    has_color: bool,
}

impl SpEncoder {
    pub fn new(codec: &ModelCodec) -> Self {
        let books = &codec.codebooks;
        Self {
            position: PositionQuantizer::new(&codec.quant),
            frame: FrameCodec::new(FrameBits::SPATIAL),
            color_frame: FrameCodec::new(FrameBits::COLOR),
            sigma_p: LogNearest::new(&books.sigma_p, MAX_SIGMA_P_CLASSES),
            sigma_n: LogNearest::new(&books.sigma_n, MAX_SIGMA_N_CLASSES),
            sigma_c: LogNearest::new(&books.sigma_c, MAX_SIGMA_C_CLASSES),
            has_color: codec.has_color,
        }
    }

    /// Nearest codebook entries (log distance, see `classify`) for the node's σ vectors.
    /// `c` is 0 when the node or the model has no colour.
    pub fn classify(&self, node: &SpNode) -> SigmaClassIds {
        let c = match (&node.color, self.has_color) {
            (Some(color), true) => self.sigma_c.nearest(color.sigma_c.to_array()) as u8,
            _ => 0,
        };
        SigmaClassIds {
            p: self.sigma_p.nearest(node.sigma_p.to_array()),
            n: self.sigma_n.nearest(node.sigma_n.to_array()),
            c,
        }
    }

    /// Appends `record_len()` bytes to `out`. A model with colour and a node without writes
    /// black with the identity frame. Class ids wider than their field are masked.
    pub fn encode(&self, node: &SpNode, classes: SigmaClassIds, out: &mut Vec<u8>) {
        let mu = self.position.pack(self.position.encode(node.mu_p));
        let f_p = self.frame.pack(self.frame.encode(&node.frame_p));
        let f_n = self.frame.pack(self.frame.encode(&node.frame_n));
        let bits: u128 = (u128::from(mu) << 72)
            | (u128::from(f_p) << 48)
            | (u128::from(f_n) << 24)
            | (u128::from(classes.p & 0xfff) << 12)
            | u128::from(classes.n & 0xfff);
        out.extend_from_slice(&bits.to_be_bytes()[16 - SP_NODE_BYTES..]);
        if self.has_color {
            let color = node.color.unwrap_or(SpColor {
                mu_c: Vec3::ZERO,
                frame_c: [Vec3::X, Vec3::Y, Vec3::Z],
                sigma_c: Vec3::ZERO,
            });
            let f_c = self
                .color_frame
                .pack(self.color_frame.encode(&color.frame_c));
            let [r, g, b] =
                [0, 1, 2].map(|i| quantize_channel(color.mu_c[i], COLOR_CHANNEL_BITS[i]));
            let word = (f_c << 22) | (u32::from(classes.c & 0x3f) << 16) | (r << 11) | (g << 5) | b;
            out.extend_from_slice(&word.to_be_bytes());
        }
    }

    /// [`Self::classify`] then [`Self::encode`]; returns the classes used.
    pub fn encode_nearest(&self, node: &SpNode, out: &mut Vec<u8>) -> SigmaClassIds {
        let classes = self.classify(node);
        self.encode(node, classes, out);
        classes
    }

    pub fn record_len(&self) -> usize {
        record_len(self.has_color)
    }
}

/// Decodes records through sin/cos lookup tables (built once in [`SpDecoder::new`]).
#[derive(Clone, Debug)]
pub struct SpDecoder {
    position: PositionQuantizer,
    frame: FrameCodec,
    color_frame: FrameCodec,
    sigma_p: Vec<Vec3>,
    sigma_n: Vec<Vec2>,
    sigma_c: Vec<Vec3>,
    /// (sin, cos) of each σ_n class's cone half-angle γσ_n¹, for [`SpDecoder::decode_bounds`].
    cones: Vec<(f32, f32)>,
    has_color: bool,
}

fn class<T: Copy>(book: &[T], index: u32, field: &'static str) -> Result<T, CodecError> {
    book.get(index as usize)
        .copied()
        .ok_or(CodecError::ClassOutOfRange {
            field,
            index,
            len: book.len(),
        })
}

impl SpDecoder {
    pub fn new(codec: &ModelCodec) -> Self {
        let books = &codec.codebooks;
        Self {
            position: PositionQuantizer::new(&codec.quant),
            frame: FrameCodec::new(FrameBits::SPATIAL),
            color_frame: FrameCodec::new(FrameBits::COLOR),
            sigma_p: books.sigma_p.iter().map(|s| Vec3::from(*s)).collect(),
            sigma_n: books.sigma_n.iter().map(|s| Vec2::from(*s)).collect(),
            sigma_c: books.sigma_c.iter().map(|s| Vec3::from(*s)).collect(),
            cones: books
                .sigma_n
                .iter()
                .map(|s| NodeBounds::cone_of(GAMMA * s[0]))
                .collect(),
            has_color: codec.has_color,
        }
    }

    pub fn record_len(&self) -> usize {
        record_len(self.has_color)
    }

    /// The 13-byte node part of a record of exactly `record_len()` bytes, as an integer.
    #[inline]
    fn node_bits(&self, record: &[u8]) -> Result<u128, CodecError> {
        let expected = self.record_len();
        if record.len() != expected {
            return Err(CodecError::WrongLength {
                expected,
                got: record.len(),
            });
        }
        let mut wide = [0u8; 16];
        wide[16 - SP_NODE_BYTES..].copy_from_slice(&record[..SP_NODE_BYTES]);
        Ok(u128::from_be_bytes(wide))
    }

    /// The colour word of a record with colour (length already checked) and its σ_c class.
    #[inline]
    fn color_word(&self, record: &[u8]) -> Result<(u32, Vec3), CodecError> {
        let mut word = [0u8; SP_COLOR_BYTES];
        word.copy_from_slice(&record[SP_NODE_BYTES..]);
        let word = u32::from_be_bytes(word);
        Ok((word, class(&self.sigma_c, (word >> 16) & 0x3f, "sigma_c")?))
    }

    /// Decodes one record of exactly `record_len()` bytes.
    pub fn decode(&self, record: &[u8]) -> Result<SpNode, CodecError> {
        let bits = self.node_bits(record)?;
        let field = |shift: u32, width: u32| ((bits >> shift) & ((1u128 << width) - 1)) as u32;
        let sigma_p = class(&self.sigma_p, field(12, 12), "sigma_p")?;
        let sigma_n = class(&self.sigma_n, field(0, 12), "sigma_n")?;
        let color = if self.has_color {
            let (word, sigma_c) = self.color_word(record)?;
            let [br, bg, bb] = COLOR_CHANNEL_BITS;
            let mu_c = Vec3::new(
                channel_value(word >> (16 - br), br),
                channel_value(word >> bb, bg),
                channel_value(word, bb),
            );
            let frame_c = self.color_frame.decode(self.color_frame.unpack(word >> 22));
            Some(SpColor {
                mu_c,
                frame_c,
                sigma_c,
            })
        } else {
            None
        };
        Ok(SpNode {
            mu_p: self.position.decode(self.position.unpack(field(72, 32))),
            frame_p: self.frame.decode(self.frame.unpack(field(48, 24))),
            sigma_p,
            frame_n: self.frame.decode(self.frame.unpack(field(24, 24))),
            sigma_n,
            color,
        })
    }

    /// `NodeBounds::from_node(&self.decode(record)?)`, decoding only what culling reads (μ_p,
    /// σ_p, f_n³, σ_n¹) and with the cone's sine and cosine looked up per σ_n class: a client
    /// decodes every node it receives, and most of a full decode is the frames and colour it
    /// does not need for that. Refuses exactly the records `decode` refuses.
    pub fn decode_bounds(&self, record: &[u8]) -> Result<NodeBounds, CodecError> {
        let bits = self.node_bits(record)?;
        let field = |shift: u32, width: u32| ((bits >> shift) & ((1u128 << width) - 1)) as u32;
        let sigma_p = class(&self.sigma_p, field(12, 12), "sigma_p")?;
        // One cone per σ_n class: the same range check as `decode`'s.
        let cone = class(&self.cones, field(0, 12), "sigma_n")?;
        if self.has_color {
            self.color_word(record)?;
        }
        Ok(NodeBounds::with_cone(
            self.position.decode(self.position.unpack(field(72, 32))),
            sigma_p,
            self.frame.decode_axis3(self.frame.unpack(field(24, 24))),
            cone,
        ))
    }
}
