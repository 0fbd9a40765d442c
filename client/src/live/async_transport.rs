//! A [`Connection`] (TCP or WebSocket, async) as the stream's [`Transport`], for the async
//! face (`crate::remote`): the machine queues what it sends and reads what was received; the
//! driver moves both across the socket with [`AsyncTransport::connect`],
//! [`AsyncTransport::flush`] and [`AsyncTransport::receive`]. A failure goes into the
//! inbox, where the machine reads it as the link's end.

use std::collections::VecDeque;

use cas_protocol::msg::{ClientMsg, ServerMsg};

use super::{LinkPhase, Transport};
use crate::connection::Connection;

pub struct AsyncTransport {
    url: String,
    conn: Option<Connection>,
    tried: bool,
    /// The connection failed; nothing more is read or written.
    broken: bool,
    inbox: VecDeque<Result<ServerMsg, String>>,
    outbox: Vec<ClientMsg>,
}

impl AsyncTransport {
    /// Not connected yet: the driver calls [`AsyncTransport::connect`].
    pub fn new(url: &str) -> Self {
        AsyncTransport {
            url: url.to_owned(),
            conn: None,
            tried: false,
            broken: false,
            inbox: VecDeque::new(),
            outbox: Vec::new(),
        }
    }

    pub fn needs_connect(&self) -> bool {
        !self.tried
    }

    /// Whether there is anything to write.
    pub fn has_outgoing(&self) -> bool {
        !self.outbox.is_empty() && !self.broken
    }

    pub async fn connect(&mut self) {
        self.tried = true;
        match Connection::connect(&self.url).await {
            Ok(conn) => self.conn = Some(conn),
            Err(e) => self.fail(format!("connecting to {}: {e}", self.url)),
        }
    }

    /// Writes everything the machine queued.
    pub async fn flush(&mut self) {
        let Some(conn) = self.conn.as_mut().filter(|_| !self.broken) else {
            self.outbox.clear();
            return;
        };
        for msg in std::mem::take(&mut self.outbox) {
            if let Err(e) = conn.send(&msg).await {
                return self.fail(format!("sending: {e}"));
            }
        }
    }

    /// Waits for the next message (or the connection's end).
    pub async fn receive(&mut self) {
        let Some(conn) = self.conn.as_mut().filter(|_| !self.broken) else {
            return;
        };
        match conn.recv().await {
            Ok(msg) => self.inbox.push_back(Ok(msg)),
            Err(e) => self.fail(e.to_string()),
        }
    }

    /// Says Bye and closes.
    pub async fn close(&mut self) {
        if let Some(conn) = self.conn.as_mut() {
            if !self.broken {
                let _ = conn.send(&ClientMsg::Bye).await;
            }
            conn.close().await;
        }
        self.broken = true;
    }

    fn fail(&mut self, why: String) {
        self.broken = true;
        self.inbox.push_back(Err(why));
    }
}

impl Transport for AsyncTransport {
    fn phase(&self) -> LinkPhase {
        if self.conn.is_some() || !self.inbox.is_empty() {
            LinkPhase::Open
        } else {
            LinkPhase::Connecting
        }
    }

    fn send(&mut self, msg: &ClientMsg) -> Result<(), String> {
        if !self.broken {
            self.outbox.push(msg.clone());
        }
        Ok(())
    }

    fn try_recv(&mut self) -> Option<Result<ServerMsg, String>> {
        self.inbox.pop_front()
    }

    fn bytes_in(&self) -> u64 {
        self.conn.as_ref().map_or(0, Connection::bytes_in)
    }

    fn bytes_out(&self) -> u64 {
        self.conn.as_ref().map_or(0, Connection::bytes_out)
    }
}
