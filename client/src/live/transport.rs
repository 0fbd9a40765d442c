//! The link a [`super::LiveStream`] drives: never blocking, errors as text (each transport
//! words its own).

use cas_protocol::msg::{ClientMsg, ServerMsg};

/// What a transport's socket is doing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkPhase {
    Connecting,
    Open,
    Closed(String),
}

/// A message link that never blocks.
pub trait Transport {
    fn phase(&self) -> LinkPhase;
    fn send(&mut self, msg: &ClientMsg) -> Result<(), String>;
    fn try_recv(&mut self) -> Option<Result<ServerMsg, String>>;
    fn bytes_in(&self) -> u64;
    fn bytes_out(&self) -> u64;
    /// Waits up to `timeout` for something to receive (headless drivers); a link that
    /// cannot wait (the browser's) returns at once.
    fn wait(&mut self, _timeout: std::time::Duration) {}
}
