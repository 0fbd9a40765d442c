//! The light visibility the server streams for the cut (thesis ch. 7): one byte per node,
//! refined as the server's computation goes from coarse nodes to fine ones. Values of an
//! older light stay until the new light's arrive, so moving the light never flashes the model
//! unshadowed.

use std::collections::HashMap;

use cas_protocol::NodeId;
use cas_protocol::msg::{LightRequest, ShadowUpdate, ShadowUpdateError};
use thiserror::Error;

use super::ClientSession;

/// Why a Shadows message was refused (nothing of it is applied).
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ShadowApplyError {
    #[error("shadows: {0}")]
    Malformed(#[from] ShadowUpdateError),
    #[error("shadows for node {0:?}, which this client does not hold")]
    NotHeld(NodeId),
}

/// The light this session asked for and the visibility received for it.
#[derive(Debug, Default)]
pub(super) struct ShadowState {
    /// The last SetLight sent: its seq and light (`None`: off).
    pub(super) light: Option<(u32, LightRequest)>,
    pub(super) next_seq: u32,
    values: HashMap<NodeId, u8>,
    complete: bool,
}

impl ClientSession {
    /// Asks for `light` (or none): the message to send. Old values stay until new ones come.
    pub fn set_light(&mut self, light: Option<LightRequest>) -> cas_protocol::msg::ClientMsg {
        let s = &mut self.shadows;
        s.next_seq = s.next_seq.wrapping_add(1);
        let seq = s.next_seq;
        s.complete = false;
        match light {
            Some(request) => s.light = Some((seq, request)),
            None => {
                s.light = None;
                s.values.clear();
            }
        }
        cas_protocol::msg::ClientMsg::SetLight { seq, light }
    }

    /// The light asked for, if any.
    pub fn light(&self) -> Option<&LightRequest> {
        self.shadows.light.as_ref().map(|(_, l)| l)
    }

    /// The SetLight that asks for the current light again (after a Resume or a reopen).
    pub fn light_request(&mut self) -> Option<cas_protocol::msg::ClientMsg> {
        let light = *self.light()?;
        Some(self.set_light(Some(light)))
    }

    /// Applies a Shadows message; one for an earlier SetLight is ignored (`Ok(0)`). Returns
    /// the values taken.
    pub fn apply_shadows(&mut self, update: &ShadowUpdate) -> Result<usize, ShadowApplyError> {
        update.check()?;
        let current = self.shadows.light.map(|(seq, _)| seq);
        if current != Some(update.light_seq) {
            return Ok(0);
        }
        if let Some(&id) = update.nodes.iter().find(|&&id| !self.held.is_held(id)) {
            return Err(ShadowApplyError::NotHeld(id));
        }
        let s = &mut self.shadows;
        for (&id, &v) in update.nodes.iter().zip(&update.visibility) {
            s.values.insert(id, v);
        }
        s.complete = update.complete;
        Ok(update.nodes.len())
    }

    /// The visible fraction of the light at a node, when one was received.
    pub fn visibility(&self, id: NodeId) -> Option<f32> {
        self.shadows
            .values
            .get(&id)
            .map(|&v| cas_protocol::msg::visibility_fraction(v))
    }

    /// Whether the server said every cut node has its final value for the current light,
    /// and every node of the cut has one.
    pub fn shadows_complete(&self) -> bool {
        self.shadows.light.is_some()
            && self.shadows.complete
            && self
                .held
                .cut
                .iter()
                .all(|c| self.shadows.values.contains_key(&c.id))
    }
}
