//! The page's WebSocket as the stream's [`Transport`].

use crate::connection::{LinkState, WebConnection};
use cas_protocol::msg::{ClientMsg, ServerMsg};

use super::{LinkPhase, Transport};

impl Transport for WebConnection {
    fn phase(&self) -> LinkPhase {
        match self.state() {
            LinkState::Connecting => LinkPhase::Connecting,
            LinkState::Open => LinkPhase::Open,
            LinkState::Closed { code, reason } if reason.is_empty() => {
                LinkPhase::Closed(format!("connection closed (code {code})"))
            }
            LinkState::Closed { code, reason } => {
                LinkPhase::Closed(format!("connection closed (code {code}: {reason})"))
            }
        }
    }

    fn send(&mut self, msg: &ClientMsg) -> Result<(), String> {
        WebConnection::send(self, msg).map_err(|e| e.to_string())
    }

    fn try_recv(&mut self) -> Option<Result<ServerMsg, String>> {
        WebConnection::try_recv(self).map(|r| r.map_err(|e| e.to_string()))
    }

    fn bytes_in(&self) -> u64 {
        WebConnection::bytes_in(self)
    }

    fn bytes_out(&self) -> u64 {
        WebConnection::bytes_out(self)
    }
}
