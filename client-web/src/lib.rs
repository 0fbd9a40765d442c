//! `cas-web`: the viewer as a web page. The wasm32 build runs eframe's web runner around the
//! shared client crate — its session, renderer (WGSL shaders, GPU point generation on WebGPU;
//! CPU generation with the software rasteriser where WebGL2 has no compute) and camera paths —
//! and streams over the page's WebSocket (`cas_client::connection` on wasm32). The URL
//! parameters, the reconnect/Resume state machine and the page's report are plain Rust, built
//! and tested natively as well; only [`web`] touches the browser.

pub mod params;
pub mod report;

#[cfg(target_arch = "wasm32")]
mod web;
