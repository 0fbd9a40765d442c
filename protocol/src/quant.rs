//! Quantization parameters of a model: the bounding box the node positions are quantized over
//! (10-11-11 bits for SP μ_p, 16 bits per axis for DP positions) and the f64 offset that was
//! removed from the input coordinates before anything became f32.

use serde::{Deserialize, Serialize};

use crate::codebook::Codebooks;
use crate::dp::DpCodecParams;

/// Kind of samples a model holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelKind {
    Statistical,
    Differential,
}

/// Bounding box and offset shared by every codec of a model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct QuantParams {
    /// World coordinates = local (f32) + `offset` (f64). Keeps LIDAR precision.
    pub offset: [f64; 3],
    /// Model-local bounding box of all node means / samples.
    pub bbox_min: [f32; 3],
    pub bbox_max: [f32; 3],
}

/// Everything a client needs to decode the nodes of one model (the startup phase of §5.2.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCodec {
    pub kind: ModelKind,
    pub quant: QuantParams,
    pub codebooks: Codebooks,
    /// Whether each node carries colour (SP: 4 bytes per node; DP: 3 bytes per colour group).
    pub has_color: bool,
    /// Differential models: ε, δ and the log ranges their records are quantized over
    /// (`None` for statistical models, whose codebooks are in `codebooks`).
    pub dp: Option<DpCodecParams>,
}
