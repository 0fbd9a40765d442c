//! Per-client cut mirrors and their refinement (thesis §5.2.3, Fig 5.7): the server keeps a
//! copy of every client's tree cut, refines it against each View the client sends and answers
//! with the splits and merges that carry the client's cut to the same state. Models are
//! decoded once into [`ServedModel`] and shared by all sessions.

mod coherence;
mod elide;
mod entry;
mod mirror;
mod model;
mod prefetch;
mod refine;
pub mod synthetic;

pub use mirror::{CutError, CutMirror};
pub use model::{ModelError, ServedModel};
pub use refine::MAX_UPDATE_PAYLOAD_BYTES;

#[cfg(test)]
mod tests;
