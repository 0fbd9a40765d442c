//! bincode 2 encoding of the messages, under a size limit so a hostile length inside a message
//! cannot make the decoder allocate more than a frame could carry. Trailing bytes after a
//! message are an error: a payload is exactly one message.
//!
//! A server payload is a [`ServerWire`]: a plain message, or an Update in its packed form
//! (`super::packed`), which a session sends once the client's Hello asked for it.
//! [`decode_server`] unpacks it, so a client sees an [`ServerMsg::Update`] either way.

use bincode::config::{Configuration, Limit, LittleEndian, Varint};
use thiserror::Error;

use super::client::ClientMsg;
use super::packed::{PackError, RecordLayout, pack_update, unpack_update};
use super::server::{ServerMsg, Update};
use crate::frame::MAX_FRAME_BYTES;

type WireConfig = Configuration<LittleEndian, Varint, Limit<MAX_FRAME_BYTES>>;

fn config() -> WireConfig {
    bincode::config::standard().with_limit::<MAX_FRAME_BYTES>()
}

/// A payload that is not exactly one valid message.
#[derive(Debug, Error)]
pub enum DecodeError {
    #[error("malformed message: {0}")]
    Malformed(#[from] bincode::error::DecodeError),
    #[error("{extra} trailing bytes after the message")]
    TrailingBytes { extra: usize },
    #[error("malformed packed update: {0}")]
    Packed(#[from] PackError),
}

/// What a server payload holds: a message as it is, or an Update packed.
#[derive(serde::Deserialize)]
enum ServerWire {
    Msg(ServerMsg),
    Packed(Vec<u8>),
}

/// [`ServerWire`] for encoding, by reference.
#[derive(serde::Serialize)]
enum ServerWireRef<'a> {
    Msg(&'a ServerMsg),
    Packed(&'a [u8]),
}

/// A message that cannot be encoded (only when it exceeds the size limit).
#[derive(Debug, Error)]
#[error("cannot encode message: {0}")]
pub struct EncodeError(#[from] bincode::error::EncodeError);

fn decode<T: serde::de::DeserializeOwned>(payload: &[u8]) -> Result<T, DecodeError> {
    let (msg, used) = bincode::serde::decode_from_slice(payload, config())?;
    if used != payload.len() {
        return Err(DecodeError::TrailingBytes {
            extra: payload.len() - used,
        });
    }
    Ok(msg)
}

fn encode<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    Ok(bincode::serde::encode_to_vec(msg, config())?)
}

pub fn encode_client(msg: &ClientMsg) -> Result<Vec<u8>, EncodeError> {
    encode(msg)
}

pub fn decode_client(payload: &[u8]) -> Result<ClientMsg, DecodeError> {
    decode(payload)
}

pub fn encode_server(msg: &ServerMsg) -> Result<Vec<u8>, EncodeError> {
    encode(&ServerWireRef::Msg(msg))
}

/// `update` packed for a client that asked for packed Updates; plain when it cannot be packed
/// or packing would not make it smaller.
pub fn encode_update_packed(update: Update, layout: RecordLayout) -> Result<Vec<u8>, EncodeError> {
    let packed = pack_update(&update, layout);
    let wire = match &packed {
        Some(p) => Some(encode(&ServerWireRef::Packed(p))?),
        None => None,
    };
    // The plain form carries every record byte and at least a byte per op: when the packed
    // wire is clearly below that, the plain encoding need not be made to know it loses.
    let plain_at_least = update.payload_bytes() + update.ops.len();
    let wire = match wire {
        Some(w) if w.len() + 8 < plain_at_least => return Ok(w),
        other => other,
    };
    let plain = encode_server(&ServerMsg::Update(update))?;
    match (packed, wire) {
        (Some(p), Some(w)) if p.len() + 8 < plain.len() && w.len() < plain.len() => Ok(w),
        _ => Ok(plain),
    }
}

pub fn decode_server(payload: &[u8]) -> Result<ServerMsg, DecodeError> {
    match decode(payload)? {
        ServerWire::Msg(msg) => Ok(msg),
        ServerWire::Packed(bytes) => Ok(ServerMsg::Update(unpack_update(&bytes)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codebook::Codebooks;
    use crate::msg::{Camera, DeltaOp, ErrorCode, ModelInfo, ModelSummary, Update, View, ViewMode};
    use crate::node_id::NodeId;
    use crate::quant::{ModelCodec, ModelKind, QuantParams};

    fn client_msgs() -> Vec<ClientMsg> {
        vec![
            ClientMsg::Hello {
                version: 1,
                client_name: "probe".into(),
                packed_updates: true,
                token: Some("cas1.e30.AAAA".into()),
            },
            ClientMsg::OpenModel {
                name: "bunny".into(),
            },
            ClientMsg::View(View {
                seq: 7,
                camera: Camera {
                    eye: [1.0, 2.0, 3.0],
                    target: [0.0; 3],
                    up: [0.0, 1.0, 0.0],
                    fov_y_rad: 0.9,
                    near: 0.1,
                    far: 10.0,
                },
                viewport_px: [1024, 768],
                mode: ViewMode::OnDemand {
                    window_px: [1, 2, 3, 4],
                },
                budget_bytes: Some(4096),
            }),
            ClientMsg::Resume {
                model: "lion".into(),
                cut: vec![NodeId(2), NodeId(6), NodeId(7)],
                hollow: vec![NodeId(1)],
            },
            ClientMsg::Ping { nonce: u64::MAX },
            ClientMsg::Bye,
            ClientMsg::SetLight {
                seq: 1,
                light: Some(crate::msg::LightRequest {
                    source: crate::msg::LightSource::Point {
                        position: [1.0, -2.0, 3.5],
                        radius: 0.25,
                    },
                    shadows: crate::msg::ShadowKind::Soft,
                }),
            },
            ClientMsg::SetLight {
                seq: u32::MAX,
                light: None,
            },
        ]
    }

    fn server_msgs() -> Vec<ServerMsg> {
        let codec = ModelCodec {
            dp: None,
            kind: ModelKind::Statistical,
            quant: QuantParams {
                offset: [1e6, 2.5, -3.0],
                bbox_min: [-1.0; 3],
                bbox_max: [1.0; 3],
            },
            codebooks: Codebooks {
                sigma_p: vec![[0.3, 0.2, 0.1]],
                sigma_n: vec![[0.5, 0.25]],
                sigma_c: vec![],
            },
            has_color: false,
        };
        vec![
            ServerMsg::Welcome {
                version: 1,
                server_name: "cas".into(),
                packed_updates: false,
                models: vec![ModelSummary {
                    name: "bunny".into(),
                    kind: ModelKind::Statistical,
                    nodes: 1000,
                    input_points: 35947,
                }],
            },
            ServerMsg::ModelInfo(ModelInfo {
                up: None,
                name: "bunny".into(),
                codec,
                nodes: 1000,
                max_depth: 12,
                input_points: 35947,
            }),
            ServerMsg::Update(Update {
                seq: 3,
                view_seq: 7,
                ops: vec![
                    DeltaOp::Root {
                        record: Some(vec![9; 13]),
                    },
                    DeltaOp::split(NodeId(1), vec![1; 26]),
                    DeltaOp::Split {
                        node: NodeId(2),
                        children: vec![1; 13],
                        elided: crate::msg::Elided {
                            left: true,
                            right: false,
                        },
                    },
                    DeltaOp::merge(NodeId(1)),
                    DeltaOp::Merge {
                        node: NodeId(2),
                        record: Some(vec![3; 13]),
                    },
                ],
                cut_len: 1,
                cut_digest: 0xDEAD_BEEF,
                converged: false,
            }),
            ServerMsg::Error {
                code: ErrorCode::BadView,
                message: "nan".into(),
            },
            ServerMsg::Pong { nonce: 5 },
            ServerMsg::Bye,
            ServerMsg::Shadows(crate::msg::ShadowUpdate {
                light_seq: 4,
                nodes: vec![NodeId(2), NodeId(3), NodeId(900)],
                visibility: vec![0, 128, 255],
                complete: true,
            }),
        ]
    }

    #[test]
    fn messages_round_trip() {
        for msg in client_msgs() {
            let bytes = encode_client(&msg).expect("encode");
            assert_eq!(decode_client(&bytes).expect("decode"), msg);
        }
        for msg in server_msgs() {
            let bytes = encode_server(&msg).expect("encode");
            assert_eq!(decode_server(&bytes).expect("decode"), msg);
        }
    }

    #[test]
    fn garbage_is_a_typed_error() {
        // An enum tag far beyond the variants, then noise.
        assert!(matches!(
            decode_client(&[0xFF, 0xFF, 0x13, 0x37]),
            Err(DecodeError::Malformed(_))
        ));
        assert!(matches!(
            decode_server(&[200, 1, 2, 3]),
            Err(DecodeError::Malformed(_))
        ));
        assert!(matches!(decode_client(&[]), Err(DecodeError::Malformed(_))));
        // A string claiming 2^40 bytes must fail on the limit, not allocate.
        let mut huge = vec![1u8]; // OpenModel
        huge.push(253); // varint u64 marker
        huge.extend_from_slice(&(1u64 << 40).to_le_bytes());
        assert!(matches!(
            decode_client(&huge),
            Err(DecodeError::Malformed(_))
        ));
        // Deterministic pseudo-random noise never panics.
        let mut state = 0x1234_5678_u64;
        for len in 0..256 {
            let bytes: Vec<u8> = (0..len)
                .map(|_| {
                    state = crate::msg::splitmix64(state);
                    state as u8
                })
                .collect();
            let _ = decode_client(&bytes);
            let _ = decode_server(&bytes);
        }
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let mut bytes = encode_client(&ClientMsg::Bye).expect("encode");
        bytes.push(0);
        assert!(matches!(
            decode_client(&bytes),
            Err(DecodeError::TrailingBytes { extra: 1 })
        ));
    }

    #[test]
    fn truncated_message_is_an_error() {
        let bytes = encode_client(&ClientMsg::Hello {
            version: 1,
            client_name: "abc".into(),
            packed_updates: false,
            token: None,
        })
        .expect("encode");
        for cut in 0..bytes.len() {
            assert!(
                decode_client(&bytes[..cut]).is_err(),
                "prefix of {cut} bytes decoded"
            );
        }
    }
}
