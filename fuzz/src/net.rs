//! What a network peer sends: the stream header and frames, client and server messages, and
//! packed Updates.

use cas_protocol::frame::{self, FrameError, PREFIX_BYTES};
use cas_protocol::msg::packed::{pack_update, unpack_update};
use cas_protocol::msg::{
    ClientMsg, RecordLayout, ServerMsg, canonical_order, decode_client, decode_server,
    encode_client, encode_server,
};
use cas_protocol::stream_header::{self, HEADER_BYTES};

/// A byte stream as a connection reads it: the 8-byte header, then frames, each payload
/// decoded as a client message and as a server message.
pub fn frames(data: &[u8]) {
    let Some((header, mut rest)) = data.split_at_checked(HEADER_BYTES) else {
        let _ = stream_header::check(data);
        return;
    };
    let _ = stream_header::check(header);
    // A small limit as well as the real one, so both refusal paths are reached.
    let limit = if header[0] & 1 == 0 {
        frame::MAX_FRAME_BYTES
    } else {
        64
    };
    loop {
        match frame::parse_with_limit(rest, limit) {
            Ok((payload, used)) => {
                assert_eq!(used, PREFIX_BYTES + payload.len(), "a frame's length");
                assert!(!payload.is_empty() && payload.len() <= limit);
                client_msg(payload);
                server_msg(payload);
                rest = &rest[used..];
            }
            Err(FrameError::Incomplete) => {
                assert!(frame::check_with_limit(rest, limit).is_err());
                return;
            }
            Err(FrameError::Invalid(_)) => return,
        }
    }
}

/// A client message: one that decodes encodes to bytes that decode to it again.
pub fn client_msg(data: &[u8]) {
    let Ok(msg) = decode_client(data) else {
        return;
    };
    if let ClientMsg::View(view) = &msg {
        // The server validates every View before using it; the check itself must hold up.
        let _ = view.validate();
    }
    let bytes = encode_client(&msg).expect("a decoded message encodes");
    let again = decode_client(&bytes).expect("an encoded message decodes");
    assert!(same_client(&again, &msg), "{msg:?} came back as {again:?}");
}

/// Equality that counts NaN as equal to itself (a View may carry NaN, which the server then
/// refuses; the codec must carry it through unchanged).
fn same_client(a: &ClientMsg, b: &ClientMsg) -> bool {
    a == b || format!("{a:?}") == format!("{b:?}")
}

/// A server message, plain or packed: one that decodes encodes to bytes that decode to it
/// again (packed Updates come back in canonical order, and re-pack losslessly).
pub fn server_msg(data: &[u8]) {
    let Ok(msg) = decode_server(data) else {
        return;
    };
    let bytes = encode_server(&msg).expect("a decoded message encodes");
    let again = decode_server(&bytes).expect("an encoded message decodes");
    assert!(
        again == msg || format!("{again:?}") == format!("{msg:?}"),
        "{msg:?} came back as {again:?}"
    );
    if let ServerMsg::Update(update) = &msg {
        repack(update);
    }
}

/// A packed Update body (format byte, method, body): one that unpacks packs again to bytes
/// that unpack to the same Update.
pub fn packed_update(data: &[u8]) {
    if let Ok(update) = unpack_update(data) {
        repack(&update);
    }
}

/// Packs `update` with every layout its records may have; whatever packs must unpack to the
/// same Update in canonical order.
fn repack(update: &cas_protocol::msg::Update) {
    let layouts = [
        RecordLayout::Opaque,
        RecordLayout::Statistical {
            position_bits: [11, 11, 10],
            color: false,
        },
        RecordLayout::Statistical {
            position_bits: [10, 11, 11],
            color: true,
        },
    ];
    for layout in layouts {
        if let Some(packed) = pack_update(update, layout) {
            let back = unpack_update(&packed).expect("a packed Update unpacks");
            assert_eq!(back, canonical_order(update), "{layout:?}");
        }
    }
}
