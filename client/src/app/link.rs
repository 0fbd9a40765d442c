//! The viewer's link to the streaming server: a thin adapter that runs [`Connection`] (TCP or
//! WebSocket, the same async transport the probe uses) on a small tokio runtime of its own, on
//! a background thread, and talks to it through channels. The UI thread never blocks: opening
//! returns at once (connecting happens on the thread), sends are queued (those made while
//! connecting go out once the socket is open), and received messages wait in an inbox drained
//! with [`Link::try_recv`]; headless code waits with [`Link::recv_timeout`]. Dropping the link
//! cancels a connect in progress, or sends Bye and closes. Byte counters are the connection's
//! own, framing and handshake included.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::time::Duration;

use cas_protocol::msg::{ClientMsg, ServerMsg};
use thiserror::Error;
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender, unbounded_channel};
use tokio::sync::oneshot;

use crate::connection::{ByteCounters, ConnError, Connection, Endpoint};

/// How long opening the socket (and the WebSocket upgrade) may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Debug, Error)]
pub enum LinkError {
    /// A malformed address, reported before anything is started.
    #[error(transparent)]
    BadUrl(ConnError),
    /// `reason` is in the message and deliberately not an error source, so error chains
    /// (anyhow's `{:#}`) do not print it twice.
    #[error("connecting to {addr}: {reason}")]
    Connect { addr: String, reason: ConnError },
    #[error("connecting to {addr}: no answer within {timeout:?}")]
    ConnectTimeout { addr: String, timeout: Duration },
    #[error("starting the network thread: {0}")]
    Thread(std::io::Error),
    #[error(transparent)]
    Conn(#[from] ConnError),
    #[error("the connection is closed")]
    Closed,
}

/// What the network thread reports, in order.
enum Event {
    Open,
    Message(ServerMsg),
    /// The last event: the link is over.
    Failed(LinkError),
}

/// Where the link is in its life, as the UI thread last saw it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkState {
    Connecting,
    Open,
    Closed,
}

pub struct Link {
    outbox: UnboundedSender<ClientMsg>,
    /// Never sent: dropping it tells a connect in progress to give up.
    _cancel: oneshot::Sender<()>,
    inbox: Receiver<Event>,
    state: LinkState,
    counters: Arc<ByteCounters>,
    pub endpoint: Endpoint,
}

impl Link {
    /// Starts connecting to `tcp://HOST:PORT`, `HOST:PORT` or `ws://HOST:PORT/PATH` and returns
    /// at once; only a malformed address (or a failure to start the thread) fails here.
    pub fn open(url: &str) -> Result<Self, LinkError> {
        let endpoint = Endpoint::parse(url.trim()).map_err(LinkError::BadUrl)?;
        let counters = Arc::new(ByteCounters::default());
        let (outbox, commands) = unbounded_channel();
        let (events, inbox) = std::sync::mpsc::channel();
        let (cancel, cancelled) = oneshot::channel();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(LinkError::Thread)?;
        let (ep, c) = (endpoint.clone(), Arc::clone(&counters));
        std::thread::Builder::new()
            .name("cas-link".into())
            .spawn(move || runtime.block_on(run(ep, c, commands, cancelled, events)))
            .map_err(LinkError::Thread)?;
        Ok(Link {
            outbox,
            _cancel: cancel,
            inbox,
            state: LinkState::Connecting,
            counters,
            endpoint,
        })
    }

    pub fn state(&self) -> LinkState {
        self.state
    }

    /// Queues `msg`; it is written as soon as the socket is open. Fails only once the UI
    /// thread has seen the link end: if the network thread has just ended (a refused
    /// connect can end it before Hello is queued), the message is dropped and the reason
    /// waits in the inbox, where the caller reads it next — not a bare "closed" here.
    pub fn send(&mut self, msg: &ClientMsg) -> Result<(), LinkError> {
        if self.state == LinkState::Closed {
            return Err(LinkError::Closed);
        }
        let _ = self.outbox.send(msg.clone());
        Ok(())
    }

    fn take(&mut self, event: Event) -> Result<Option<ServerMsg>, LinkError> {
        match event {
            Event::Open => {
                self.state = LinkState::Open;
                Ok(None)
            }
            Event::Message(m) => Ok(Some(m)),
            Event::Failed(e) => {
                self.state = LinkState::Closed;
                Err(e)
            }
        }
    }

    /// The next message, waiting at most `timeout`; `Ok(None)` on timeout.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<ServerMsg>, LinkError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.inbox.recv_timeout(left) {
                Ok(event) => match self.take(event)? {
                    Some(m) => return Ok(Some(m)),
                    None => continue,
                },
                Err(RecvTimeoutError::Timeout) => return Ok(None),
                Err(RecvTimeoutError::Disconnected) => return Err(self.closed()),
            }
        }
    }

    /// The next message if one is waiting.
    pub fn try_recv(&mut self) -> Result<Option<ServerMsg>, LinkError> {
        loop {
            match self.inbox.try_recv() {
                Ok(event) => match self.take(event)? {
                    Some(m) => return Ok(Some(m)),
                    None => continue,
                },
                Err(TryRecvError::Empty) => return Ok(None),
                Err(TryRecvError::Disconnected) => return Err(self.closed()),
            }
        }
    }

    fn closed(&mut self) -> LinkError {
        self.state = LinkState::Closed;
        LinkError::Closed
    }

    /// Bytes received on the socket so far (payloads, framing, handshake).
    pub fn bytes_in(&self) -> u64 {
        self.counters.bytes_in()
    }

    /// Bytes sent on the socket so far (payloads, framing, handshake).
    pub fn bytes_out(&self) -> u64 {
        self.counters.bytes_out()
    }
}

/// The network thread: connect (abandoned if the link is dropped first), then forward in both
/// directions until either side ends.
async fn run(
    endpoint: Endpoint,
    counters: Arc<ByteCounters>,
    mut commands: UnboundedReceiver<ClientMsg>,
    cancelled: oneshot::Receiver<()>,
    events: Sender<Event>,
) {
    let addr = endpoint.url.clone();
    let connect = tokio::time::timeout(
        CONNECT_TIMEOUT,
        Connection::connect_endpoint(endpoint, counters),
    );
    let mut conn = tokio::select! {
        connected = connect => match connected {
            Ok(Ok(conn)) => conn,
            Ok(Err(reason)) => {
                let _ = events.send(Event::Failed(LinkError::Connect { addr, reason }));
                return;
            }
            Err(_) => {
                let timeout = CONNECT_TIMEOUT;
                let _ = events.send(Event::Failed(LinkError::ConnectTimeout { addr, timeout }));
                return;
            }
        },
        // The link was dropped (cancelled) while connecting; queued messages are moot.
        _ = cancelled => return,
    };
    if events.send(Event::Open).is_err() {
        return conn.close().await;
    }
    loop {
        tokio::select! {
            // Cancel-safe: a partly read frame stays buffered in `conn`.
            received = conn.recv() => {
                let (event, last) = match received {
                    Ok(msg) => (Event::Message(msg), false),
                    Err(e) => (Event::Failed(e.into()), true),
                };
                if events.send(event).is_err() || last {
                    break;
                }
            }
            command = commands.recv() => match command {
                Some(msg) => {
                    if let Err(e) = conn.send(&msg).await {
                        let _ = events.send(Event::Failed(e.into()));
                        break;
                    }
                }
                None => {
                    let _ = conn.send(&ClientMsg::Bye).await;
                    break;
                }
            },
        }
    }
    conn.close().await;
}
