//! Measurement tools that are not part of the viewer: readers for the peers' real file formats
//! (QSplat 1.0 `.qs`, COPC), models of how their viewers stream those files, and the commands
//! that compare them with our statistical points byte for byte; and `load`, many streaming
//! sessions against a local server with the server's CPU and its own latency histogram.

pub mod attack;
pub mod copc;
pub mod curve;
pub mod fidelity;
pub mod link;
pub mod load;
pub mod ours;
pub mod path;
pub mod points;
pub mod qsplat;
pub mod report;
pub mod shadow;
pub mod sweep;
pub mod tile_scan;
