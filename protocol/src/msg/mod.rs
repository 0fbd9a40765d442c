//! Wire messages between a client and the streaming server (thesis §5.2.1–5.2.3, Fig 5.7):
//! the session handshake, the startup phase (model codec and codebooks), the camera a client
//! reports and the cut deltas the server answers with. Plain serde types encoded with bincode 2
//! under a size limit; framing lives in [`crate::frame`]. Decoding never panics on garbage: every
//! failure is a typed [`DecodeError`].

mod client;
mod codec;
mod digest;
mod id_list;
mod light;
pub mod packed;
mod server;

pub use client::{Camera, ClientMsg, MAX_NAME_BYTES, MAX_VIEWPORT_PX, View, ViewError, ViewMode};
pub use codec::{
    DecodeError, EncodeError, decode_client, decode_server, encode_client, encode_server,
    encode_update_packed,
};
pub use digest::{cut_digest, cut_digest_term, splitmix64};
pub use light::{
    LightRequest, LightSource, NoLightSource, ShadowKind, ShadowUpdate, ShadowUpdateError,
    parse_light_values, visibility_byte, visibility_fraction,
};
pub use packed::{PackError, RecordLayout, canonical_order};
pub use server::{
    DeltaOp, Elided, ErrorCode, ModelInfo, ModelSummary, ServerMsg, UpAxisHint, Update,
};

/// Version both ends put in their stream header (`crate::stream_header`) and in
/// Hello/Welcome; a mismatch in Hello is answered with [`ErrorCode::BadVersion`].
pub const PROTOCOL_VERSION: u32 = 7;
