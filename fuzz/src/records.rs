//! Node records as a client decodes them, under a codec that also comes from the peer: the
//! input is a u16 (little-endian) length, that many bytes of a server message (a ModelInfo),
//! then records.

use cas_protocol::dp::DpDecoder;
use cas_protocol::msg::{ServerMsg, decode_server};
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::codec::SpDecoder;

pub fn records(data: &[u8]) {
    let Some((len, rest)) = data.split_first_chunk::<2>() else {
        return;
    };
    let Some((info, records)) = rest.split_at_checked(usize::from(u16::from_le_bytes(*len))) else {
        return;
    };
    let Ok(ServerMsg::ModelInfo(info)) = decode_server(info) else {
        return;
    };
    match info.codec.kind {
        ModelKind::Statistical => {
            let decoder = SpDecoder::new(&info.codec);
            let record_len = decoder.record_len();
            assert!(record_len == 13 || record_len == 17);
            for record in records.chunks(record_len) {
                let node = decoder.decode(record);
                let bounds = decoder.decode_bounds(record);
                assert_eq!(
                    node.is_ok(),
                    bounds.is_ok(),
                    "decode and decode_bounds disagree on {record:02x?}"
                );
            }
        }
        ModelKind::Differential => {
            let Some(params) = &info.codec.dp else {
                return;
            };
            let Ok(decoder) = DpDecoder::new(&info.codec.quant, params) else {
                return;
            };
            let mut rest = records;
            while !rest.is_empty() {
                match decoder.decode(rest) {
                    Ok((_, used)) => {
                        assert!(used > 0 && used <= rest.len(), "a record's length");
                        rest = &rest[used..];
                    }
                    Err(_) => return,
                }
            }
        }
    }
}
