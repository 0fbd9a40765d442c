//! Node payload received again after a fresh reopen of the same model: what the client held
//! (its cut and every ancestor) against the records an Update carries.

use std::collections::HashSet;

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, Update};

use crate::session::ClientSession;

/// The cut and every ancestor of it whose record the client holds (not the hollow ones).
pub(super) fn held_ids(session: &ClientSession) -> HashSet<NodeId> {
    let mut held = HashSet::new();
    for (id, _) in session.cut() {
        let mut node = Some(id);
        while let Some(n) = node {
            if !held.insert(n) {
                break;
            }
            node = n.parent();
        }
    }
    held.retain(|&id| session.record(id).is_some());
    held
}

/// Payload bytes of `update` for nodes in `held`.
pub(super) fn resent_bytes(held: &HashSet<NodeId>, update: &Update) -> u64 {
    let mut bytes = 0;
    for op in &update.ops {
        match op {
            DeltaOp::Root {
                record: Some(record),
            } if held.contains(&NodeId::ROOT) => {
                bytes += record.len() as u64;
            }
            DeltaOp::Merge {
                node,
                record: Some(record),
            } if held.contains(node) => {
                bytes += record.len() as u64;
            }
            DeltaOp::Split {
                node,
                children,
                elided,
            } => {
                let Some([left, right]) = node.children() else {
                    continue;
                };
                let mut sent = [(left, elided.left), (right, elided.right)]
                    .into_iter()
                    .filter(|(_, gone)| !gone)
                    .peekable();
                if sent.peek().is_some() && sent.all(|(c, _)| held.contains(&c)) {
                    bytes += children.len() as u64;
                }
            }
            _ => {}
        }
    }
    bytes
}
