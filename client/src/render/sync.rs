//! Keeping a renderer's node store equal to a session's cut, one delta at a time: nodes that
//! left the cut free their slots, new ones are decoded and inserted, and whatever cannot be
//! drawn is reported, never dropped silently. Every front end mirrors its cut through here.

use cas_protocol::{NodeId, SpNode};

use crate::render::NodeStore;
use crate::session::ClientSession;

/// What [`sync_store`] changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StoreSync {
    pub inserted: usize,
    pub removed: usize,
    /// Nodes the store refused (non-finite) or could not decode, with why.
    pub failed: Vec<(NodeId, String)>,
}

/// Makes `store` hold exactly the session's cut: decodes and inserts only nodes it does not
/// hold yet, frees the slots of nodes that left the cut.
pub fn sync_store(store: &mut NodeStore, session: &ClientSession) -> StoreSync {
    let mut report = StoreSync::default();
    if session.is_differential() {
        // DPs are drawn by the DP renderer (`sync_dps`); nothing of them goes here.
        store.clear();
        return report;
    }
    let stale: Vec<NodeId> = store
        .iter()
        .map(|(_, s)| s.id)
        .filter(|id| !session.is_in_cut(*id))
        .collect();
    for id in stale {
        store.remove(id);
        report.removed += 1;
    }
    let mut fresh: Vec<(NodeId, SpNode)> = Vec::new();
    for (id, record) in session.cut() {
        if store.slot_of(id).is_some() {
            continue;
        }
        match session.decoder().decode(record) {
            Ok(node) => fresh.push((id, node)),
            Err(e) => report.failed.push((id, e.to_string())),
        }
    }
    for (id, node) in fresh {
        match store.insert(id, &node) {
            Ok(_) => report.inserted += 1,
            Err(e) => report.failed.push((id, e.to_string())),
        }
    }
    // Light visibility (thesis ch. 7): what the server sent, lit where it sent nothing.
    let ids: Vec<NodeId> = store.iter().map(|(_, s)| s.id).collect();
    for id in ids {
        store.set_visibility(id, session.visibility(id).unwrap_or(1.0));
    }
    report
}

/// Makes `store` hold exactly the session's cut of differential points (unchanged slots are
/// not re-uploaded by the renderer). Nothing for a statistical model.
pub fn sync_dps(
    store: &mut crate::render::dp::DpStore,
    session: &ClientSession,
) -> Result<(), crate::render::dp::DpStoreError> {
    if !session.is_differential() {
        store.clear();
        return Ok(());
    }
    let (dps, colors) = session.cut_dp_arrays();
    store.set_dps(&dps, colors.as_deref())
}
