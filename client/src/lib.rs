//! `cas-client` is everything a viewer of streamed context-aware samples shares, native or web:
//! the connection to the server, the session that mirrors the client's cut from the server's
//! Updates, the renderer that turns nodes into points, and camera paths. Desktop and browser
//! front ends are thin shells around it.

#[cfg(not(target_arch = "wasm32"))]
pub mod app;
pub mod camera_path;
#[cfg(all(feature = "cli", not(target_arch = "wasm32")))]
pub mod cli;
#[cfg(not(target_arch = "wasm32"))]
pub mod connection;
pub mod egui_target;
pub mod live;
// In the browser the one transport is the page's WebSocket; the native module needs tokio.
#[cfg(target_arch = "wasm32")]
#[path = "connection/web.rs"]
pub mod connection;
#[cfg(not(target_arch = "wasm32"))]
pub mod remote;
pub mod render;
pub mod session;
pub mod ui;

#[cfg(test)]
mod test_fixtures;
