//! Parsing one op's payload into held-set slots, for either kind of model. Statistical
//! payloads are fixed-length records; differential payloads are colour-grouped blocks
//! (`cas_protocol::dp::group`) holding exactly the op's nodes, stored per node as a padded
//! slot (the 14- or 15-byte record, zero padding, then RGB) so the held set keeps fixed slots.

use std::sync::Arc;

use cas_protocol::ModelCodec;
use cas_protocol::dp::{DP_MAX_RECORD_BYTES, DpCodecError, DpDecoder, DpNode, decode_block};
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::SpDecoder;
use cas_protocol::view::NodeBounds;

use super::SessionError;

/// Bytes of one held DP: the longest record, then its colour.
pub const DP_SLOT_BYTES: usize = DP_MAX_RECORD_BYTES + 3;

/// How this session's records are decoded.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // one per session; the decoders hold their lookup tables
pub(super) enum NodeCodec {
    Statistical(Arc<SpDecoder>),
    Differential {
        decoder: DpDecoder,
        has_color: bool,
    },
    /// A differential model whose codec parameters cannot decode anything; every op fails.
    Unusable(String),
}

impl NodeCodec {
    /// `sp`: the session's statistical decoder for `codec` (shared, see `shared_decoder`).
    pub fn new(codec: &ModelCodec, sp: &Arc<SpDecoder>) -> Self {
        match codec.kind {
            ModelKind::Statistical => NodeCodec::Statistical(Arc::clone(sp)),
            ModelKind::Differential => match &codec.dp {
                None => NodeCodec::Unusable("the model info has no DP codec parameters".into()),
                Some(params) => match DpDecoder::new(&codec.quant, params) {
                    Ok(decoder) => NodeCodec::Differential {
                        decoder,
                        has_color: codec.has_color,
                    },
                    Err(e) => NodeCodec::Unusable(e.to_string()),
                },
            },
        }
    }

    /// Bytes of one held slot.
    pub fn slot_len(&self) -> usize {
        match self {
            NodeCodec::Statistical(d) => d.record_len(),
            NodeCodec::Differential { .. } | NodeCodec::Unusable(_) => DP_SLOT_BYTES,
        }
    }

    /// Splits an op's payload into `count` slots with their culling data; every malformed
    /// payload is an error naming the op.
    pub fn parse(
        &self,
        payload: &[u8],
        count: usize,
        seq: u64,
        op: usize,
    ) -> Result<Vec<(Vec<u8>, NodeBounds)>, SessionError> {
        match self {
            NodeCodec::Statistical(decoder) => {
                let len = decoder.record_len();
                if payload.len() != count * len {
                    return Err(SessionError::WrongRecordLength {
                        seq,
                        op,
                        expected: count * len,
                        got: payload.len(),
                    });
                }
                payload
                    .chunks_exact(len)
                    .map(|record| {
                        let bounds = decoder
                            .decode_bounds(record)
                            .map_err(|source| SessionError::BadRecord { seq, op, source })?;
                        Ok((record.to_vec(), bounds))
                    })
                    .collect()
            }
            NodeCodec::Differential { decoder, has_color } => {
                let bad = |source: DpCodecError| SessionError::BadDpPayload { seq, op, source };
                let block = decode_block(decoder, payload, *has_color).map_err(bad)?;
                if block.nodes.len() != count {
                    return Err(SessionError::WrongNodeCount {
                        seq,
                        op,
                        expected: count,
                        got: block.nodes.len(),
                    });
                }
                let mut out = Vec::with_capacity(count);
                for (i, node) in block.nodes.iter().enumerate() {
                    let start = block.record_offsets[i] as usize;
                    let rest = payload.get(start..).unwrap_or(&[]);
                    let len = cas_protocol::dp::record_len(rest).map_err(bad)?;
                    let mut slot = vec![0u8; DP_SLOT_BYTES];
                    slot[..len].copy_from_slice(&rest[..len]);
                    if let Some(rgb) = block.colors.as_ref().and_then(|c| c.get(i)) {
                        slot[DP_MAX_RECORD_BYTES..].copy_from_slice(rgb);
                    }
                    out.push((slot, NodeBounds::from_dp(node)));
                }
                Ok(out)
            }
            NodeCodec::Unusable(message) => Err(SessionError::UnusableCodec {
                seq,
                message: message.clone(),
            }),
        }
    }

    /// Culling data of a held slot (it was checked when it arrived).
    pub fn slot_bounds(&self, slot: &[u8]) -> Option<NodeBounds> {
        match self {
            NodeCodec::Statistical(d) => d.decode_bounds(slot).ok(),
            NodeCodec::Differential { .. } => {
                self.slot_dp(slot).map(|(n, _)| NodeBounds::from_dp(&n))
            }
            NodeCodec::Unusable(_) => None,
        }
    }

    /// The DP and colour of a held slot of a differential model.
    pub fn slot_dp(&self, slot: &[u8]) -> Option<(DpNode, Option<[u8; 3]>)> {
        let NodeCodec::Differential { decoder, has_color } = self else {
            return None;
        };
        let (node, _) = decoder.decode(slot).ok()?;
        let color = slot
            .get(DP_MAX_RECORD_BYTES..DP_SLOT_BYTES)
            .filter(|_| *has_color)
            .map(|c| [c[0], c[1], c[2]]);
        Some((node, color))
    }
}
