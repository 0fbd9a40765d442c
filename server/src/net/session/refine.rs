//! A View's refinement and its Update on the wire: small models on the session's own task,
//! large ones refined and encoded on the blocking pool (`Limits::inline_refine_max_nodes`).

use std::sync::Arc;

use cas_protocol::msg::{
    ErrorCode, RecordLayout, ServerMsg, Update, View, encode_server, encode_update_packed,
};
use tokio::time::Instant;

use super::super::transport::Transport;
use super::{Flow, OpenModel, Session};
use crate::cut::CutError;

impl<T: Transport> Session<T> {
    pub(super) async fn refine(&mut self, view: &View) -> Flow {
        let started = Instant::now();
        let Some(mut open) = self.open.take() else {
            return Flow::Continue;
        };
        if open.entry.info.nodes <= self.state.limits.inline_refine_max_nodes {
            let result = open.mirror.apply_view(view);
            self.open = Some(open);
            return match result {
                Ok(update) => self.send_update(update, started).await,
                Err(e) => self.refine_failed(e).await,
            };
        }
        // A large model: refine and encode on the blocking pool.
        let view = *view;
        let packed = self.packed_updates;
        let work = move || {
            let result = open.mirror.apply_view(&view).map(|update| {
                let memory = open.mirror.memory_bytes();
                (encode_for_wire(&open, update, packed), memory)
            });
            (open, result)
        };
        // If the refinement panicked, the mirror went with it.
        let (open, result) = match self.on_refine_pool("refinement", work).await {
            Ok(done) => done,
            Err(flow) => return flow,
        };
        self.open = Some(open);
        match result {
            Ok((Ok(payload), memory)) => {
                if let Flow::Close = self.check_memory(memory + payload.len()).await {
                    return Flow::Close;
                }
                self.send_encoded_update(payload, started).await
            }
            Ok((Err(e), _)) => self.fail(ErrorCode::Internal, e.to_string(), true).await,
            Err(e) => self.refine_failed(e).await,
        }
    }

    /// Runs `work` on the blocking pool, at most one per core at a time, in the order sessions
    /// asked (tokio's semaphore is fair), so an expensive refinement delays the sessions of
    /// large models queued with it and no others. `Err` is the flow to return: the slots are
    /// gone (shutdown), or `work` panicked (`what` failed; the session is told and closed).
    pub(super) async fn on_refine_pool<R: Send + 'static>(
        &mut self,
        what: &str,
        work: impl FnOnce() -> R + Send + 'static,
    ) -> Result<R, Flow> {
        let Ok(permit) = Arc::clone(&self.state.refine_slots).acquire_owned().await else {
            return Err(Flow::Close);
        };
        let done = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            work()
        })
        .await;
        match done {
            Ok(result) => Ok(result),
            Err(e) => {
                tracing::error!(peer = %self.peer, "{what} failed: {e}");
                let message = format!("{what} failed");
                Err(self.fail(ErrorCode::Internal, message, true).await)
            }
        }
    }

    async fn refine_failed(&mut self, e: CutError) -> Flow {
        match e {
            CutError::BadView(e) => self.fail(ErrorCode::BadView, e.to_string(), false).await,
            e => self.fail(ErrorCode::Internal, e.to_string(), false).await,
        }
    }

    pub(super) async fn send_update(&mut self, update: Update, started: Instant) -> Flow {
        let Some(open) = &self.open else {
            return Flow::Continue;
        };
        tracing::trace!(
            peer = %self.peer,
            model = %open.entry.info.name,
            seq = update.seq,
            ops = update.ops.len(),
            "update"
        );
        let mirror_bytes = open.mirror.memory_bytes();
        match encode_for_wire(open, update, self.packed_updates) {
            Ok(payload) => {
                // The session holds the mirror and this encoded Update until the peer reads it.
                if let Flow::Close = self.check_memory(mirror_bytes + payload.len()).await {
                    return Flow::Close;
                }
                self.send_encoded_update(payload, started).await
            }
            Err(e) => self.fail(ErrorCode::Internal, e.to_string(), true).await,
        }
    }

    async fn send_encoded_update(&mut self, payload: Vec<u8>, started: Instant) -> Flow {
        match self.send_payload(payload).await {
            Ok(()) => {
                self.state.metrics.update_sent(started.elapsed());
                // Nodes that entered the cut get their light visibility right after.
                self.send_shadows().await
            }
            Err(_) => Flow::Close,
        }
    }
}

/// An Update as its wire payload: packed for a client that reads packed Updates, else plain.
fn encode_for_wire(
    open: &OpenModel,
    update: Update,
    packed: bool,
) -> Result<Vec<u8>, cas_protocol::msg::EncodeError> {
    match packed {
        true => encode_update_packed(update, RecordLayout::of(open.entry.served.codec())),
        false => encode_server(&ServerMsg::Update(update)),
    }
}
