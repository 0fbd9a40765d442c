//! INTERFACE STUB — the protocol helper replaces the bodies; signatures are the contract.

use glam::Vec3;

use crate::sp::SpNode;

/// Which uniform numbers feed the Gaussian transforms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleMode {
    /// Sobol sequence: the same points every frame (no temporal aliasing).
    Quasi,
    /// A seeded PRNG, for comparison.
    Pseudo { seed: u64 },
}

/// A point generated from a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratedPoint {
    pub position: Vec3,
    pub normal: Vec3,
    /// RGB in [0, 1]; a neutral grey when the node has no colour.
    pub color: Vec3,
}

/// Appends `count` points generated from `node` (§3.2.2) to `out`.
pub fn generate_points(_node: &SpNode, _count: u32, _mode: SampleMode, _out: &mut Vec<GeneratedPoint>) {
    unimplemented!()
}
