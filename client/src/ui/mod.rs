//! The egui pieces every front end shows, native window and web page alike: mouse and
//! keyboard camera control with the on-demand window drag ([`input`]), the settings widgets
//! for statistical and differential points and for streaming ([`settings`]), and the stats
//! panel ([`stats`]) with the frame time's moving average ([`frame_clock`]), and the view's area with
//! its image ([`view_area`]). The front ends differ only in how they connect (a connect dialog on the
//! desktop, the page's URL in the browser) and where the GPU device comes from.

pub mod frame_clock;
pub mod input;
pub mod settings;
pub mod shadows;
pub mod stats;
pub mod view_area;
