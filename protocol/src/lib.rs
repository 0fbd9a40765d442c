//! `cas-protocol` is the contract between the server and every client: the byte formats of
//! statistical and differential nodes (thesis ch. 4), the codebooks and quantization parameters
//! that give those bytes meaning, the node-id scheme of the tree, the wire messages and their
//! framing, and the CPU reference for turning a node into points (thesis §3.2.2–3.2.4).
//! It does no I/O and depends on no runtime, GPU or UI crate, so it compiles for wasm32 and both
//! ends of a connection share one definition of every byte.

pub mod angles;
pub mod codebook;
pub mod dp;
pub mod frame;
pub mod generate;
pub mod msg;
pub mod node_id;
pub mod point_count;
pub mod prng;
pub mod quant;
pub mod sobol;
pub mod sp;
pub mod stream_header;
pub mod varint;
pub mod view;

pub use codebook::Codebooks;
pub use node_id::NodeId;
pub use quant::{ModelCodec, QuantParams};
pub use sp::{SpColor, SpNode};
