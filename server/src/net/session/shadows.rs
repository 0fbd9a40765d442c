//! A session's light: SetLight picks (or starts) the model's computation for it, and every
//! Update and every finished wave of that computation is followed by the visibility of the
//! cut's nodes the client does not have at its current precision.

use std::collections::HashMap;

use cas_protocol::NodeId;
use cas_protocol::msg::{ErrorCode, LightRequest, ServerMsg, ShadowUpdate};
use tokio::sync::watch;

use super::super::transport::Transport;
use super::{Flow, Session};
use crate::shadow::service::{JobLease, LightError};

/// What this session's client was sent of its light.
pub(super) struct SessionShadows {
    seq: u32,
    job: JobLease,
    /// Per node: the value sent and whether it was the node's own (final) value.
    sent: HashMap<NodeId, (u8, bool)>,
    complete_sent: bool,
}

/// Resolves when the computation made progress; never while there is none to wait for.
pub(super) async fn progressed(progress: &mut Option<watch::Receiver<usize>>) {
    match progress {
        Some(rx) => {
            if rx.changed().await.is_err() {
                // The computation is gone (cancelled): nothing more will come.
                *progress = None;
                std::future::pending::<()>().await;
            }
        }
        None => std::future::pending::<()>().await,
    }
}

impl<T: Transport> Session<T> {
    pub(super) async fn set_light(&mut self, seq: u32, light: Option<LightRequest>) -> Flow {
        let Some(open) = &self.open else {
            return self
                .fail(ErrorCode::NoModelOpen, "SetLight before OpenModel", false)
                .await;
        };
        let Some(request) = light else {
            self.shadows = None;
            self.shadow_progress = None;
            return Flow::Continue;
        };
        // The new lease is taken before the old one is dropped, so asking for the same light
        // again never cancels its computation.
        let job = match open.entry.shadows.job(&request) {
            Ok(job) => job,
            Err(e) => {
                self.shadows = None;
                self.shadow_progress = None;
                return match e {
                    LightError::Busy => self.fail(ErrorCode::MemoryLimit, e.to_string(), false),
                    LightError::Shadow(_) => self.fail(ErrorCode::BadLight, e.to_string(), false),
                }
                .await;
            }
        };
        self.shadow_progress = Some(job.subscribe());
        self.shadows = Some(SessionShadows {
            seq,
            job,
            sent: HashMap::new(),
            complete_sent: false,
        });
        self.send_shadows().await
    }

    /// Sends the visibility of every cut node whose value changed since it was last sent.
    pub(super) async fn send_shadows(&mut self) -> Flow {
        let (Some(open), Some(shadows)) = (&self.open, &mut self.shadows) else {
            return Flow::Continue;
        };
        let model = &open.entry.served;
        let mut pairs = Vec::new();
        let mut complete = true;
        for index in open.mirror.cut_indices() {
            let id = model.node_id(index);
            let (value, own) = shadows.job.value(index);
            complete &= own;
            let stale = match shadows.sent.get(&id) {
                Some(&(_, true)) => false,
                Some(&sent) => sent != (value, own),
                None => true,
            };
            if stale {
                shadows.sent.insert(id, (value, own));
                pairs.push((id, value));
            }
        }
        if pairs.is_empty() && (!complete || shadows.complete_sent) {
            return Flow::Continue;
        }
        shadows.complete_sent = complete;
        pairs.sort_unstable_by_key(|&(id, _)| id);
        let update = ShadowUpdate {
            light_seq: shadows.seq,
            nodes: pairs.iter().map(|&(id, _)| id).collect(),
            visibility: pairs.iter().map(|&(_, v)| v).collect(),
            complete,
        };
        self.reply(&ServerMsg::Shadows(update)).await
    }
}
