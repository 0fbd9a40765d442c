//! The viewer application: the streaming client that keeps a renderer's nodes equal to the
//! server's cut, the orbit/fly camera, and (native) the eframe window around them.

pub mod controller;
pub mod link;
pub mod panels;
pub mod stream;
pub mod viewer;
