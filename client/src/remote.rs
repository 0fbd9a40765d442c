//! The async face of the stream machine ([`LiveStream`] over an [`AsyncTransport`]), the
//! shape of mini-redis' client, for the headless tools (`probe`, `load`): open a model, then
//! one View per frame answered by Updates that the [`ClientSession`] applies and checks
//! against the server's cut digest. The machine does the protocol exactly as in the viewer
//! and the browser: a lost link is reconnected with back-off and resumed with the cut by id,
//! so the server sends none of it again; only a model rebuilt under its name (or a refused
//! Resume) is opened afresh, and the node payload that then comes again is counted in
//! [`RemoteSession::resent_payload_bytes`]. This face only moves bytes and waits.

use std::time::{Duration, Instant};

use cas_protocol::msg::{Camera, ModelInfo, ViewMode};
use thiserror::Error;

use crate::camera_path::ModelFrame;
use crate::live::{AsyncTransport, LiveStream, Status, StreamTotals};
use crate::session::ClientSession;

/// Why a session step failed.
#[derive(Debug, Error)]
pub enum RemoteError {
    /// The stream ended: a refused first connect, a server Error that ends the session, a
    /// codec this client cannot decode.
    #[error("{0}")]
    Failed(String),
    /// The link was lost during a step that does not resume.
    #[error("the link was lost: {0}")]
    LinkLost(String),
    #[error("the link stayed down after {attempts} attempts to resume; last: {last}")]
    GaveUp { attempts: u32, last: String },
}

/// What one frame cost and produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameStats {
    /// Socket bytes received for this frame (framing included; a resume's handshake too).
    pub bytes_in: u64,
    pub payload_bytes: usize,
    pub ops: usize,
    pub splits: usize,
    pub merges: usize,
    pub converged: bool,
    /// View sent → its Update received.
    pub update_ms: f64,
    pub apply_ms: f64,
    pub nodes_in_cut: usize,
    /// Reconnections this frame needed (0 normally).
    pub resumes: u32,
}

/// How a lost link is retried: `attempts` connections, waiting `first_delay`, then twice as
/// long each time up to `max_delay`.
#[derive(Clone, Copy, Debug)]
pub struct Retry {
    pub attempts: u32,
    pub first_delay: Duration,
    pub max_delay: Duration,
}

impl Default for Retry {
    fn default() -> Self {
        Self {
            attempts: 8,
            first_delay: Duration::from_millis(250),
            max_delay: Duration::from_secs(8),
        }
    }
}

/// Whether a lost link is resumed while driving.
#[derive(Clone, Copy)]
enum OnLoss<'a> {
    Fail,
    Resume(&'a Retry),
}

/// A connected session with one model open.
pub struct RemoteSession {
    stream: LiveStream<AsyncTransport>,
    epoch: Instant,
    frame: Option<ModelFrame>,
    /// Socket bytes of the startup phase (handshake, ModelInfo, initial Update).
    pub startup_bytes_in: u64,
    pub startup_ms: f64,
    /// Sessions continued with Resume after a lost link.
    pub resumes: u32,
    /// Node payload received again for nodes this client held when its link was lost (only a
    /// fresh reopen after a refused Resume sends any).
    pub resent_payload_bytes: u64,
}

impl RemoteSession {
    /// Connects, opens `model` and applies its initial Update.
    pub async fn open(url: &str, model: &str, client_name: &str) -> Result<Self, RemoteError> {
        let started = Instant::now();
        let stream =
            LiveStream::new(url, Some(model.to_owned()), client_name).first_connect_fatal();
        let mut s = RemoteSession {
            stream,
            epoch: started,
            frame: None,
            startup_bytes_in: 0,
            startup_ms: 0.0,
            resumes: 0,
            resent_payload_bytes: 0,
        };
        s.drive(OnLoss::Fail, |st| st.status() == &Status::Streaming)
            .await?;
        if s.frame.is_none() {
            return Err(RemoteError::Failed("streaming without a model".into()));
        }
        s.startup_bytes_in = s.stream.bytes_in();
        s.startup_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(s)
    }

    /// The open model's session: always there between calls (every call returns with the
    /// model streaming); `None` only inside a fresh reopen.
    pub fn session(&self) -> Option<&ClientSession> {
        self.stream.session()
    }

    /// The open model's frame (centre, radius, up) for camera paths.
    pub fn frame(&self) -> Option<&ModelFrame> {
        self.frame.as_ref()
    }

    /// Sends one View and applies Updates until the one answering it has arrived; a lost
    /// link is an error.
    pub async fn step(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> Result<FrameStats, RemoteError> {
        let before = (self.stream.totals, self.stream.bytes_in());
        let seq = self.send_view(camera, viewport_px, mode, budget_bytes)?;
        let apply_ms = self.drive(OnLoss::Fail, |st| !st.is_in_flight(seq)).await?;
        Ok(self.frame_stats(before, seq, apply_ms))
    }

    /// [`Self::step`], resuming (with `retry`'s back-off) and sending the View again whenever
    /// the link is lost; any other failure is returned at once.
    pub async fn step_resuming(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
        retry: &Retry,
    ) -> Result<FrameStats, RemoteError> {
        self.stream.set_retry(
            retry.first_delay.as_secs_f64() * 1e3,
            retry.max_delay.as_secs_f64() * 1e3,
        );
        let before = (self.stream.totals, self.stream.bytes_in());
        let mut apply_ms = 0.0;
        loop {
            apply_ms += self
                .drive(OnLoss::Resume(retry), |st| {
                    st.status() == &Status::Streaming
                })
                .await?;
            let seq = self.send_view(camera, viewport_px, mode, budget_bytes)?;
            apply_ms += self
                .drive(OnLoss::Resume(retry), |st| {
                    st.status() != &Status::Streaming || !st.is_in_flight(seq)
                })
                .await?;
            if self.stream.status() == &Status::Streaming
                && self.stream.last_answer().is_some_and(|a| a.view_seq == seq)
            {
                return Ok(self.frame_stats(before, seq, apply_ms));
            }
        }
    }

    /// Socket bytes received over every connection of this session.
    pub fn bytes_in(&self) -> u64 {
        self.stream.bytes_in()
    }

    /// Socket bytes sent over every connection of this session.
    pub fn bytes_out(&self) -> u64 {
        self.stream.bytes_out()
    }

    pub fn model_info(&self) -> Option<&ModelInfo> {
        self.stream.info()
    }

    /// Says Bye and closes the transport.
    pub async fn close(mut self) {
        if let Some(t) = self.stream.transport_mut() {
            t.close().await;
        }
    }

    fn now_ms(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64() * 1e3
    }

    fn send_view(
        &mut self,
        camera: Camera,
        viewport_px: [u32; 2],
        mode: ViewMode,
        budget_bytes: Option<u32>,
    ) -> Result<u32, RemoteError> {
        let now_ms = self.now_ms();
        self.stream
            .send_view(now_ms, &camera, viewport_px, mode, budget_bytes)
            .ok_or_else(|| {
                RemoteError::Failed(match self.stream.last_error.clone() {
                    Some(e) => e,
                    None => format!("no View sent ({})", self.stream.status().label()),
                })
            })
    }

    fn frame_stats(
        &self,
        (t0, bytes0): (StreamTotals, u64),
        seq: u32,
        apply_ms: f64,
    ) -> FrameStats {
        let t = self.stream.totals;
        let answer = self.stream.last_answer().filter(|a| a.view_seq == seq);
        FrameStats {
            bytes_in: self.stream.bytes_in() - bytes0,
            payload_bytes: (t.payload_bytes - t0.payload_bytes) as usize,
            ops: (t.ops - t0.ops) as usize,
            splits: (t.splits - t0.splits) as usize,
            merges: (t.merges - t0.merges) as usize,
            converged: answer.is_some_and(|a| a.converged),
            update_ms: self.stream.last_latency_ms.unwrap_or(0.0),
            apply_ms,
            nodes_in_cut: self.stream.session().map_or(0, ClientSession::cut_len),
            resumes: t.resumes - t0.resumes,
        }
    }

    /// Ticks the machine and moves its bytes until `done`; returns the milliseconds spent
    /// in the machine (applying Updates).
    async fn drive(
        &mut self,
        on_loss: OnLoss<'_>,
        done: impl Fn(&LiveStream<AsyncTransport>) -> bool,
    ) -> Result<f64, RemoteError> {
        let mut machine_ms = 0.0;
        loop {
            let ticked = Instant::now();
            let now_ms = self.now_ms();
            self.stream
                .tick(now_ms, &mut |url| Ok(AsyncTransport::new(url)));
            machine_ms += ticked.elapsed().as_secs_f64() * 1e3;
            if let Some(info) = self.stream.take_opened() {
                self.frame = Some(ModelFrame::of(&info));
            }
            self.resumes = self.stream.totals.resumes;
            self.resent_payload_bytes = self.stream.totals.resent_payload_bytes;
            let last = || self.stream.last_error.clone().unwrap_or_default();
            match (self.stream.status(), on_loss) {
                (Status::Failed(why), _) => return Err(RemoteError::Failed(why.clone())),
                (Status::Reconnecting { .. }, OnLoss::Fail) => {
                    return Err(RemoteError::LinkLost(last()));
                }
                (Status::Reconnecting { attempt }, OnLoss::Resume(retry))
                    if *attempt > retry.attempts =>
                {
                    return Err(RemoteError::GaveUp {
                        attempts: retry.attempts,
                        last: last(),
                    });
                }
                _ => {}
            }
            if done(&self.stream) {
                return Ok(machine_ms);
            }
            let wake_at_ms = self.stream.wake_at_ms();
            match self.stream.transport_mut() {
                Some(t) if t.needs_connect() => t.connect().await,
                Some(t) if t.has_outgoing() => t.flush().await,
                Some(t) => t.receive().await,
                None => {
                    // Waiting to retry a lost link.
                    let wait_ms = wake_at_ms.map_or(10.0, |at| (at - self.now_ms()).max(0.0));
                    tokio::time::sleep(Duration::from_secs_f64(wait_ms / 1e3)).await;
                }
            }
        }
    }
}
