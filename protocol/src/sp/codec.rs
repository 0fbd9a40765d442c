//! INTERFACE STUB — the protocol helper replaces the bodies; signatures are the contract.

use thiserror::Error;

use super::SpNode;
use crate::quant::ModelCodec;

pub const SP_NODE_BYTES: usize = 13;
pub const SP_COLOR_BYTES: usize = 4;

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
    ClassOutOfRange { field: &'static str, index: u32, len: usize },
}

/// Encodes float nodes of one model into 13/17-byte records.
pub struct SpEncoder {/* quant + codebooks */}

impl SpEncoder {
    pub fn new(_codec: &ModelCodec) -> Self {
        unimplemented!()
    }
    /// Nearest codebook entries for the node's σ vectors.
    pub fn classify(&self, _node: &SpNode) -> SigmaClassIds {
        unimplemented!()
    }
    /// Appends `record_len()` bytes to `out`.
    pub fn encode(&self, _node: &SpNode, _classes: SigmaClassIds, _out: &mut Vec<u8>) {
        unimplemented!()
    }
    pub fn record_len(&self) -> usize {
        unimplemented!()
    }
}

/// Decodes records through sin/cos lookup tables.
pub struct SpDecoder {/* quant + codebooks + LUTs */}

impl SpDecoder {
    pub fn new(_codec: &ModelCodec) -> Self {
        unimplemented!()
    }
    pub fn record_len(&self) -> usize {
        unimplemented!()
    }
    pub fn decode(&self, _record: &[u8]) -> Result<SpNode, CodecError> {
        unimplemented!()
    }
}
