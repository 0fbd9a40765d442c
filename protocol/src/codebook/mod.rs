//! Codebooks of representative standard deviations (§4.2.1): a node stores only the index of
//! its class, 12 bits for σ_p and σ_n, 6 bits for σ_c.

pub mod grid;
mod wire;

use serde::{Deserialize, Serialize};

pub use wire::CodebookWireError;

/// Largest codebook sizes the 12/12/6-bit class fields can address.
pub const MAX_SIGMA_P_CLASSES: usize = 1 << 12;
pub const MAX_SIGMA_N_CLASSES: usize = 1 << 12;
pub const MAX_SIGMA_C_CLASSES: usize = 1 << 6;

/// The σ class centres of one model.
/// On the wire a [`Codebooks`] is one compact blob (`wire`); in memory, plain vectors.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(into = "wire::CodebooksWire", try_from = "wire::CodebooksWire")]
pub struct Codebooks {
    /// σ_p classes, each descending, model-local units.
    pub sigma_p: Vec<[f32; 3]>,
    /// σ_n classes, each descending, radians.
    pub sigma_n: Vec<[f32; 2]>,
    /// σ_c classes, each descending, RGB in [0, 1]; empty without colour.
    pub sigma_c: Vec<[f32; 3]>,
}
