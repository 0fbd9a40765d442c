//! Differential points (thesis §2.2, §4.1, §5.1): the float DP, its 13-byte record (+1 or +2
//! rectangle bytes), colour groups, and the per-pixel normal a renderer evaluates.
//!
//! A DP p is a second-order patch of surface: position x_p, principal frame (û_p, v̂_p,
//! n̂_p = û_p × v̂_p), signed principal curvatures λ_u, λ_v (|λ_u| ≥ |λ_v|, `dN(û) = −λ_u û`,
//! see [`DpNode`]) and a rectangle r_p = [−a, a] × [−b, b] on its tangent plane.
//!
//! # Rendering contract (§5.1)
//!
//! A renderer draws r_p as a flat quad at `x_p + u û_p + v v̂_p`, u ∈ [−a, a], v ∈ [−b, b],
//! depth-tested, and shades each fragment with the normal of eq. 5.3 evaluated at that
//! fragment's (u, v), with ρ = λ_v/λ_u:
//!
//! ```text
//! r   = √(u² + v²)
//! ψ   = (u² + ρ v²) / r
//! k   = asin(clamp(λ_u ψ, −1, 1)) / ψ,   k = λ_u when |λ_u ψ| < 1e-4 (limit, also r = 0)
//! n_local = normalize((−k u, −k ρ v, 1))
//! n_model = n_local.x û_p + n_local.y v̂_p + n_local.z n̂_p
//! ```
//!
//! [`tangent_normal`] is the CPU reference of exactly this; a shader must agree with it.
//! By Lemma 1 the formula depends on λ_u only through the products λ_u u and λ_u v.
//!
//! # Wire form
//!
//! [`codec`] writes one record per DP; [`group`] frames records into colour groups. The decoder
//! needs the model's [`crate::QuantParams`] bounding box (16 bits per axis) and
//! [`DpCodecParams`] (ε, δ and the log ranges of λ_u and of explicit half extents).

pub mod codec;
pub mod dir_code;
pub mod group;
mod node;
mod params;

#[cfg(test)]
mod codec_tests;

pub use codec::{
    DP_CORE_BYTES, DP_MAX_RECORD_BYTES, DP_MIN_RECORD_BYTES, DpCodecError, DpDecoder, DpEncoder,
    record_len,
};
pub use group::{DecodedBlock, GroupWriter, decode_block, encode_block};
pub use node::{DpNode, curvature_half_extents, rho_of, tangent_normal};
pub use params::{DP_CODEC_PARAMS_BYTES, DpCodecParams, LAMBDA_RANGE_RATIO};
