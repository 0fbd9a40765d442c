//! Colour groups (§4.1: "group together DPs with the same color and write the color
//! information once for this group"). A block of DP records is a sequence of groups:
//!
//! ```text
//! block := group*
//! group := count   LEB128 u32, ≥ 1
//!          colour  3 bytes RGB8, only when the model has colour
//!          record × count   (14 or 15 bytes each, see codec)
//! ```
//!
//! Without colour a block is normally one group. Groups cut runs of equal colour in the order
//! given (the tree's breadth-first order in an archive, the send order in a message), so the
//! order of records is never changed by grouping. [`GroupWriter`] splices already encoded
//! records, so a server can forward archive bytes without re-encoding them.

use super::codec::{DpCodecError, DpDecoder, DpEncoder, record_len};
use super::node::DpNode;
use crate::dp::codec::DP_MIN_RECORD_BYTES;

/// Builds a block from records one at a time, opening a new group when the colour changes.
#[derive(Debug, Default)]
pub struct GroupWriter {
    out: Vec<u8>,
    /// Records of the open group, written after its header on flush.
    pending: Vec<u8>,
    pending_count: u32,
    pending_color: Option<[u8; 3]>,
    has_color: bool,
}

impl GroupWriter {
    pub fn new(has_color: bool) -> Self {
        Self {
            has_color,
            ..Self::default()
        }
    }

    /// Appends one encoded record with its colour (ignored when the model has no colour).
    pub fn push_record(&mut self, color: Option<[u8; 3]>, record: &[u8]) {
        let color = if self.has_color {
            Some(color.unwrap_or([0; 3]))
        } else {
            None
        };
        if self.pending_count > 0 && (color != self.pending_color || self.pending_count == u32::MAX)
        {
            self.flush();
        }
        self.pending_color = color;
        self.pending_count += 1;
        self.pending.extend_from_slice(record);
    }

    fn flush(&mut self) {
        if self.pending_count == 0 {
            return;
        }
        write_leb128(self.pending_count, &mut self.out);
        if let Some(rgb) = self.pending_color {
            self.out.extend_from_slice(&rgb);
        }
        self.out.append(&mut self.pending);
        self.pending_count = 0;
    }

    /// The finished block.
    pub fn finish(mut self) -> Vec<u8> {
        self.flush();
        self.out
    }
}

/// Encodes `nodes` (with `colors[i]` for node i when given) into one block.
pub fn encode_block(
    encoder: &DpEncoder,
    nodes: &[DpNode],
    colors: Option<&[[u8; 3]]>,
) -> Result<Vec<u8>, DpCodecError> {
    if colors.is_some_and(|c| c.len() != nodes.len()) {
        return Err(DpCodecError::BadGroup(
            "colour count differs from node count",
        ));
    }
    let mut writer = GroupWriter::new(colors.is_some());
    let mut record = Vec::with_capacity(16);
    for (i, node) in nodes.iter().enumerate() {
        record.clear();
        encoder.encode(node, &mut record)?;
        writer.push_record(colors.map(|c| c[i]), &record);
    }
    Ok(writer.finish())
}

/// Decoded contents of a block.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DecodedBlock {
    pub nodes: Vec<DpNode>,
    /// One colour per node, when the model has colour.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Byte offset of each node's record in the block.
    pub record_offsets: Vec<u32>,
}

/// Decodes a whole block; every malformed byte sequence is an error, never a panic.
pub fn decode_block(
    decoder: &DpDecoder,
    bytes: &[u8],
    has_color: bool,
) -> Result<DecodedBlock, DpCodecError> {
    let mut block = DecodedBlock {
        colors: has_color.then(Vec::new),
        ..DecodedBlock::default()
    };
    let mut pos = 0usize;
    while pos < bytes.len() {
        let (count, used) = read_leb128(&bytes[pos..])?;
        pos += used;
        if count == 0 {
            return Err(DpCodecError::BadGroup("empty group"));
        }
        let color = if has_color {
            let rgb = bytes
                .get(pos..pos + 3)
                .ok_or(DpCodecError::BadGroup("colour cut short"))?;
            pos += 3;
            Some([rgb[0], rgb[1], rgb[2]])
        } else {
            None
        };
        // A hostile count must not drive an allocation: each record needs at least 14 bytes.
        if (count as usize).saturating_mul(DP_MIN_RECORD_BYTES) > bytes.len() - pos {
            return Err(DpCodecError::BadGroup("count exceeds the bytes left"));
        }
        for _ in 0..count {
            let rest = &bytes[pos..];
            record_len(rest)?;
            let (node, used) = decoder.decode(rest)?;
            let offset =
                u32::try_from(pos).map_err(|_| DpCodecError::BadGroup("block exceeds 4 GiB"))?;
            block.record_offsets.push(offset);
            block.nodes.push(node);
            if let (Some(colors), Some(rgb)) = (block.colors.as_mut(), color) {
                colors.push(rgb);
            }
            pos += used;
        }
    }
    Ok(block)
}

fn write_leb128(mut value: u32, out: &mut Vec<u8>) {
    loop {
        let byte = (value & 0x7f) as u8;
        value >>= 7;
        if value == 0 {
            out.push(byte);
            return;
        }
        out.push(byte | 0x80);
    }
}

fn read_leb128(bytes: &[u8]) -> Result<(u32, usize), DpCodecError> {
    let mut value = 0u32;
    for (i, &byte) in bytes.iter().enumerate().take(5) {
        let bits = u32::from(byte & 0x7f);
        if i == 4 && bits > 0x0f {
            return Err(DpCodecError::BadGroup("count overflows u32"));
        }
        value |= bits << (7 * i);
        if byte & 0x80 == 0 {
            return Ok((value, i + 1));
        }
    }
    Err(DpCodecError::BadGroup("count cut short"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leb128_round_trips() {
        for value in [1u32, 127, 128, 300, 1 << 21, u32::MAX] {
            let mut out = Vec::new();
            write_leb128(value, &mut out);
            assert_eq!(read_leb128(&out).unwrap(), (value, out.len()));
        }
        assert!(read_leb128(&[0x80, 0x80]).is_err());
        assert!(read_leb128(&[0xff, 0xff, 0xff, 0xff, 0x7f]).is_err());
    }
}
