//! Rendering of a cut of statistical nodes (thesis §5.2.4, §6.2.5), with no UI and no
//! network: a [`NodeStore`] of decoded nodes, the wgpu [`Renderer`] (GPU point generation,
//! CPU generation + upload, node inspection views), an offscreen target with read-back, and
//! a pure software rasteriser for machines without any GPU adapter, so an image is always
//! produced. [`dp`] draws differential points (§5.1) the same two ways.

pub mod cpu_gen;
pub mod dp;
mod frame;
mod gpu;
pub mod gpu_node;
#[cfg(not(target_arch = "wasm32"))]
pub mod headless;
pub mod image;
pub mod node_store;
pub mod orbit;
pub mod settings;
pub mod shading;
pub mod software;
pub mod sync;
pub mod target;
pub mod uniforms;

use thiserror::Error;

pub use gpu::{FrameStats, Renderer};
pub use image::RenderedImage;
pub use node_store::{NodeStore, Slot, StoreError};
pub use settings::{Generation, RenderMode, RenderSettings, Sampling, Shading};
pub use software::SoftwareRenderer;
pub use target::OffscreenTarget;

/// Why a frame could not be produced.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("could not open the GPU device: {0}")]
    Device(String),
    #[error("unsupported MSAA sample count {0} (1 or 4)")]
    Msaa(u32),
    #[error("GPU error: {0}")]
    Gpu(String),
    #[error("image: {0}")]
    Image(String),
}

#[cfg(all(test, not(target_arch = "wasm32")))]
mod tests;
