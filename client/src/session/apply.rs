//! Applying one Update: each op is checked against the held set before it changes anything
//! (ids, depth, record lengths, decodability, who is in the cut, which records may be
//! elided), then the cut's length and digest are compared with the server's, and no node
//! without a record may be left in the cut.

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, Elided, Update};
use cas_protocol::view::NodeBounds;

use super::{ApplyStats, ClientSession, SessionError};

impl ClientSession {
    /// Applies `update`'s ops in order and verifies the resulting cut against the server's
    /// length and digest. When it fails with a node still in the cut that has no record (an
    /// elided record the Update did not get to), there is no drawable cut to keep: the session
    /// is emptied, and [`Self::resume_request`] asks for a fresh open.
    pub fn apply(&mut self, update: &Update) -> Result<ApplyStats, SessionError> {
        let result = self.apply_ops(update);
        if result.is_err() && self.held.hollow_in_cut() > 0 {
            self.held.clear();
        }
        result
    }

    fn apply_ops(&mut self, update: &Update) -> Result<ApplyStats, SessionError> {
        let seq = update.seq;
        let mut stats = ApplyStats {
            ops: update.ops.len(),
            ..ApplyStats::default()
        };
        for (op, delta) in update.ops.iter().enumerate() {
            match delta {
                DeltaOp::Root {
                    record: Some(record),
                } => {
                    let (slot, bounds) = self.parse_one(record, seq, op)?;
                    self.held.clear();
                    self.held.insert(NodeId::ROOT, &slot);
                    self.held.enter_cut(NodeId::ROOT, bounds);
                    stats.payload_bytes += record.len();
                }
                DeltaOp::Root { record: None } => {
                    self.held.clear();
                    self.held.insert_hollow(NodeId::ROOT);
                    self.held.enter_cut_hollow(NodeId::ROOT);
                }
                DeltaOp::Split {
                    node,
                    children,
                    elided,
                } => {
                    self.split(*node, children, *elided, seq, op)?;
                    stats.splits += 1;
                    stats.payload_bytes += children.len();
                }
                DeltaOp::Merge { node, record } => {
                    self.merge(*node, record.as_deref(), seq, op)?;
                    stats.merges += 1;
                    stats.payload_bytes += record.as_ref().map_or(0, Vec::len);
                }
            }
        }
        if self.held.hollow_in_cut() > 0 {
            return Err(SessionError::RecordlessInCut {
                seq,
                nodes: self.held.hollow_in_cut(),
            });
        }
        self.updates += 1;
        stats.cut_len = self.cut_len();
        if self.cut_len() != update.cut_len as usize {
            return Err(SessionError::CutLenMismatch {
                seq,
                local: self.cut_len(),
                server: update.cut_len,
            });
        }
        if self.digest() != update.cut_digest {
            return Err(SessionError::DigestMismatch {
                seq,
                local: self.digest(),
                server: update.cut_digest,
            });
        }
        Ok(stats)
    }

    /// The one record of a Root or Merge payload.
    fn parse_one(
        &self,
        record: &[u8],
        seq: u64,
        op: usize,
    ) -> Result<(Vec<u8>, NodeBounds), SessionError> {
        let mut parsed = self.codec.parse(record, 1, seq, op)?;
        parsed.pop().ok_or(SessionError::WrongNodeCount {
            seq,
            op,
            expected: 1,
            got: 0,
        })
    }

    /// Culling data of a held node's slot (checked when it arrived).
    fn held_bounds(&self, slot: &[u8], seq: u64, op: usize) -> Result<NodeBounds, SessionError> {
        self.codec
            .slot_bounds(slot)
            .ok_or_else(|| SessionError::UnusableCodec {
                seq,
                message: format!("op {op}: a held node no longer decodes"),
            })
    }

    /// The children ids of `node`, if the model can have them.
    fn children_of(&self, node: NodeId, seq: u64, op: usize) -> Result<[NodeId; 2], SessionError> {
        match (node.depth(), node.children()) {
            (Some(depth), Some(children)) if depth < self.info.max_depth => Ok(children),
            _ => Err(SessionError::BadNodeId { seq, op, node }),
        }
    }

    fn split(
        &mut self,
        node: NodeId,
        children: &[u8],
        elided: Elided,
        seq: u64,
        op: usize,
    ) -> Result<(), SessionError> {
        if self.held.len() == 0 {
            return Err(SessionError::NoRoot { seq, op });
        }
        let [left, right] = self.children_of(node, seq, op)?;
        if !self.held.is_held(node) {
            return Err(SessionError::UnknownNode { seq, op, node });
        }
        if !self.held.in_cut(node) {
            return Err(SessionError::SplitNotInCut { seq, op, node });
        }
        for child in [left, right] {
            if self.held.is_held(child) {
                return Err(SessionError::AlreadyHeld {
                    seq,
                    op,
                    node: child,
                });
            }
        }
        if self.held.len() as u64 + 2 > self.info.nodes {
            return Err(SessionError::TooManyNodes {
                seq,
                nodes: self.info.nodes,
            });
        }
        let sent = elided.records_sent();
        let mut parsed = self.codec.parse(children, sent, seq, op)?.into_iter();
        let mut arrived = Vec::with_capacity(2);
        for (child, gone) in [(left, elided.left), (right, elided.right)] {
            let record = if gone { None } else { parsed.next() };
            if record.is_none() && !gone {
                return Err(SessionError::WrongNodeCount {
                    seq,
                    op,
                    expected: sent,
                    got: 0,
                });
            }
            arrived.push((child, record));
        }
        self.held.leave_cut(node);
        for (child, record) in arrived {
            match record {
                Some((slot, bounds)) => {
                    self.held.insert(child, &slot);
                    self.held.enter_cut(child, bounds);
                }
                None => {
                    self.held.insert_hollow(child);
                    self.held.enter_cut_hollow(child);
                }
            }
        }
        Ok(())
    }

    fn merge(
        &mut self,
        node: NodeId,
        record: Option<&[u8]>,
        seq: u64,
        op: usize,
    ) -> Result<(), SessionError> {
        if self.held.len() == 0 {
            return Err(SessionError::NoRoot { seq, op });
        }
        let [left, right] = self.children_of(node, seq, op)?;
        if !self.held.is_held(node) {
            return Err(SessionError::UnknownNode { seq, op, node });
        }
        if !(self.held.in_cut(left) && self.held.in_cut(right)) {
            return Err(SessionError::MergeChildrenNotInCut { seq, op, node });
        }
        let hollow = self.held.is_hollow(node);
        let arrived = match record {
            Some(_) if !hollow => return Err(SessionError::AlreadyHeld { seq, op, node }),
            Some(record) => Some(self.parse_one(record, seq, op)?),
            None => None,
        };
        // Held records were checked on arrival.
        let bounds = match (&arrived, self.held.record(node)) {
            (Some((_, bounds)), _) => Some(*bounds),
            (None, Some(held)) => Some(self.held_bounds(held, seq, op)?),
            (None, None) => None,
        };
        for child in [left, right] {
            self.held.leave_cut(child);
            self.held.remove(child);
        }
        if let Some((slot, _)) = &arrived {
            self.held.fill(node, slot);
        }
        match bounds {
            Some(bounds) => self.held.enter_cut(node, bounds),
            None => self.held.enter_cut_hollow(node),
        }
        Ok(())
    }
}
