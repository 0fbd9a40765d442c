//! The desktop viewer's [`Link`] (TCP or WebSocket on a network thread) as the stream's
//! [`Transport`]. The link queues what is sent while it connects, so it counts as open for
//! sending at once; its failure (a refused connect included) comes as the next receive.

use std::time::Duration;

use cas_protocol::msg::{ClientMsg, ServerMsg};

use super::{LinkPhase, Transport};
use crate::app::link::{Link, LinkState};

pub struct LinkTransport {
    link: Link,
    /// A message (or the link's end) that [`Transport::wait`] received early.
    pending: Option<Result<ServerMsg, String>>,
}

impl LinkTransport {
    pub fn new(link: Link) -> Self {
        LinkTransport {
            link,
            pending: None,
        }
    }

    pub fn link(&self) -> &Link {
        &self.link
    }
}

impl Transport for LinkTransport {
    fn phase(&self) -> LinkPhase {
        match self.link.state() {
            LinkState::Connecting | LinkState::Open => LinkPhase::Open,
            // The reason was (or is about to be) received as an error.
            LinkState::Closed if self.pending.is_some() => LinkPhase::Open,
            LinkState::Closed => LinkPhase::Closed("the connection is closed".into()),
        }
    }

    fn send(&mut self, msg: &ClientMsg) -> Result<(), String> {
        self.link.send(msg).map_err(|e| e.to_string())
    }

    fn try_recv(&mut self) -> Option<Result<ServerMsg, String>> {
        if let Some(m) = self.pending.take() {
            return Some(m);
        }
        self.link.try_recv().map_err(|e| e.to_string()).transpose()
    }

    fn bytes_in(&self) -> u64 {
        self.link.bytes_in()
    }

    fn bytes_out(&self) -> u64 {
        self.link.bytes_out()
    }

    fn wait(&mut self, timeout: Duration) {
        if self.pending.is_none() && self.link.state() != LinkState::Closed {
            self.pending = self
                .link
                .recv_timeout(timeout)
                .map_err(|e| e.to_string())
                .transpose();
        }
    }
}
