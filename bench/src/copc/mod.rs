//! COPC (cloud-optimized point cloud, copc.io) files, the format Potree-style viewers stream
//! today: a reader for the LAS 1.4 header, the COPC VLRs and every hierarchy page
//! ([`read`], [`hierarchy`]), a decoder for one node's LAZ chunk ([`decode`]) and a model of
//! the byte ranges such a viewer fetches for a view ([`stream`]), the baseline our
//! statistical points are compared against.

pub mod decode;
pub mod error;
pub mod header;
pub mod hierarchy;
pub mod key;
pub mod read;
pub mod stream;

pub use decode::{CopcPoint, NodeDecoder};
pub use error::CopcError;
pub use header::{CopcInfo, LasHeader};
pub use hierarchy::{Hierarchy, HierarchyPage, Node};
pub use key::VoxelKey;
pub use read::{CopcFile, NodeCube};
pub use stream::{CopcStream, CopcUpdate, POTREE_POINT_BUDGET, front_view};

#[cfg(test)]
mod tests;
