//! Statistical points (thesis §2.3, §4.2): the float node the builder computes and the client
//! decodes to, and its 13-byte (+4 colour) code.

pub mod classify;
pub mod codec;
pub mod frame_code;
mod node;
pub mod position_code;
pub mod unified_code;

pub use codec::CodecError;
pub use codec::{SP_COLOR_BYTES, SP_NODE_BYTES, SigmaClassIds, SpDecoder, SpEncoder};
pub use node::{SpColor, SpNode};
