//! INTERFACE STUB — the protocol helper replaces the bodies; signatures are the contract.

/// γ: nodes are drawn out to γσ (99.7 % of the Gaussian).
pub const GAMMA: f32 = 3.5;

/// Table 3.1 "# quasi": points needed to cover a node whose screen extents (pixels, each
/// rounded up and clamped to 1..=4) are α¹ ≥ α² ≥ α³.
pub fn points_for_extents(_alpha_px: [f32; 3]) -> u32 {
    unimplemented!()
}
