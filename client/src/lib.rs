//! placeholder
pub mod camera_path;
pub mod render;
pub mod session;
