//! The blocking face of the stream machine ([`LiveStream`] over the viewer's [`Link`], TCP or
//! WebSocket), for headless tools (`cas-desktop render`) and tests: connect (Hello → Welcome),
//! open a model (OpenModel → ModelInfo + first Update), and [`StreamClient::converge`] for a
//! fixed camera until the server reports convergence with no further ops. The machine does
//! the protocol — View sequencing, Updates checked by the [`ClientSession`], reconnecting
//! with Resume — exactly as in the viewer and the browser; this face only waits on it.

use std::time::{Duration, Instant};

use cas_protocol::msg::{Camera, ModelInfo, ModelSummary, ViewMode};
use thiserror::Error;

use super::link::{Link, LinkError};
use crate::connection::Endpoint;
use crate::live::{LinkTransport, LiveStream, Status};
use crate::session::ClientSession;

#[derive(Debug, Error)]
pub enum StreamError {
    /// A malformed address (nothing was started).
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The stream ended: a refused first connect, a server Error that ends the session, a
    /// codec this client cannot decode.
    #[error("{0}")]
    Failed(String),
    #[error("timed out waiting for {what} ({status}; last error: {last_error})")]
    Timeout {
        what: &'static str,
        status: String,
        last_error: String,
    },
}

/// Totals since connecting, over every connection of the stream.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StreamStats {
    pub updates: u64,
    pub splits: u64,
    pub merges: u64,
    pub payload_bytes: u64,
    /// Sessions continued with Resume after a lost link.
    pub resumes: u32,
}

/// How long connecting and opening may take.
const STEP: Duration = Duration::from_secs(20);
/// The longest single wait on the link, so retries are ticked on time.
const POLL: Duration = Duration::from_millis(50);

pub struct StreamClient {
    stream: LiveStream<LinkTransport>,
    epoch: Instant,
    pub server_name: String,
    pub models: Vec<ModelSummary>,
    pub stats: StreamStats,
}

impl StreamClient {
    /// Connects and completes the handshake (blocking).
    pub fn connect(url: &str, client_name: &str) -> Result<Self, StreamError> {
        // A malformed address fails here, before any retry.
        Endpoint::parse(url.trim()).map_err(LinkError::BadUrl)?;
        let stream = LiveStream::new(url, None, client_name)
            .wait_for_open()
            .first_connect_fatal();
        let mut client = StreamClient {
            stream,
            epoch: Instant::now(),
            server_name: String::new(),
            models: Vec::new(),
            stats: StreamStats::default(),
        };
        client.pump_until("Welcome", STEP, |s| s.status() == &Status::Connected)?;
        client.server_name.clone_from(&client.stream.server_name);
        client.models.clone_from(&client.stream.models);
        Ok(client)
    }

    pub fn session(&self) -> Option<&ClientSession> {
        self.stream.session()
    }

    pub fn info(&self) -> Option<&ModelInfo> {
        self.stream.info()
    }

    /// Bytes received over every connection (payloads, framing, handshake).
    pub fn bytes_in(&self) -> u64 {
        self.stream.bytes_in()
    }

    pub fn bytes_out(&self) -> u64 {
        self.stream.bytes_out()
    }

    /// Opens `name`: ModelInfo, then the first Update (applied). Blocking.
    pub fn open(&mut self, name: &str) -> Result<&ModelInfo, StreamError> {
        self.stream.request_open(name);
        self.pump_until("ModelInfo and the first Update", STEP, |s| {
            s.status() == &Status::Streaming
        })?;
        let _ = self.stream.take_opened();
        self.stream
            .info()
            .ok_or_else(|| StreamError::Failed("no model is open".into()))
    }

    /// Asks for shadows from `light` (`None`: off); see [`LiveStream::set_light`].
    pub fn set_light(&mut self, light: Option<cas_protocol::msg::LightRequest>) {
        self.stream.set_light(light);
    }

    /// Waits until every node of the cut has its final light visibility. Blocking; a light
    /// the server refused is an error.
    pub fn wait_shadows(&mut self, timeout: Duration) -> Result<(), StreamError> {
        self.pump_until("the light visibility of the cut", timeout, |s| {
            s.light().is_none() || s.session().is_some_and(ClientSession::shadows_complete)
        })?;
        if self.stream.light().is_none() {
            let why = self.stream.last_error.clone();
            return Err(StreamError::Failed(
                why.unwrap_or_else(|| "no light was asked for".into()),
            ));
        }
        Ok(())
    }

    /// Sends Views for `camera` until one is answered by a converged Update without ops.
    /// Returns the number of Views sent.
    pub fn converge(
        &mut self,
        camera: &Camera,
        viewport_px: [u32; 2],
        budget_bytes: Option<u32>,
        timeout: Duration,
    ) -> Result<u32, StreamError> {
        let deadline = Instant::now() + timeout;
        let mut views = 0;
        // A new camera is reported even when the last one had settled.
        let mut moved = true;
        loop {
            let now_ms = self.now_ms();
            if self.stream.view_due(moved, now_ms)
                && self
                    .stream
                    .send_view(
                        now_ms,
                        camera,
                        viewport_px,
                        ViewMode::ViewDependent,
                        budget_bytes,
                    )
                    .is_some()
            {
                views += 1;
                moved = false;
            } else if !moved && self.stream.settled() {
                return Ok(views);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.timeout("a converged Update"));
            }
            self.step(left.min(POLL))?;
        }
    }

    fn now_ms(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64() * 1e3
    }

    /// Waits up to `wait` for the link, then ticks the machine; an ended stream is an error.
    fn step(&mut self, wait: Duration) -> Result<(), StreamError> {
        self.stream.wait(wait, self.now_ms());
        let now_ms = self.now_ms();
        let mut connect = |url: &str| {
            Link::open(url)
                .map(LinkTransport::new)
                .map_err(|e| e.to_string())
        };
        self.stream.tick(now_ms, &mut connect);
        let t = &self.stream.totals;
        self.stats = StreamStats {
            updates: t.updates,
            splits: t.splits,
            merges: t.merges,
            payload_bytes: t.payload_bytes,
            resumes: t.resumes,
        };
        match self.stream.status() {
            Status::Failed(why) => Err(StreamError::Failed(why.clone())),
            _ => Ok(()),
        }
    }

    fn pump_until(
        &mut self,
        what: &'static str,
        timeout: Duration,
        done: impl Fn(&LiveStream<LinkTransport>) -> bool,
    ) -> Result<(), StreamError> {
        let deadline = Instant::now() + timeout;
        // The first step opens the link without waiting.
        let mut wait = Duration::ZERO;
        loop {
            self.step(wait)?;
            if done(&self.stream) {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(self.timeout(what));
            }
            wait = left.min(POLL);
        }
    }

    fn timeout(&self, what: &'static str) -> StreamError {
        StreamError::Timeout {
            what,
            status: self.stream.status().label(),
            last_error: self
                .stream
                .last_error
                .clone()
                .unwrap_or_else(|| "none".into()),
        }
    }
}

#[cfg(test)]
mod tests;
