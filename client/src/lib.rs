//! placeholder
#[cfg(not(target_arch = "wasm32"))]
pub mod app;
pub mod camera_path;
pub mod render;
pub mod session;
