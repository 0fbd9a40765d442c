//! Applying one Update: each op is checked against the held set before it changes anything
//! (ids, depth, record lengths, decodability, who is in the cut), then the cut's length and
//! digest are compared with the server's.

use cas_protocol::NodeId;
use cas_protocol::msg::{DeltaOp, Update};
use cas_protocol::view::NodeBounds;

use super::{ApplyStats, ClientSession, SessionError};

impl ClientSession {
    /// Applies `update`'s ops in order and verifies the resulting cut against the server's
    /// length and digest.
    pub fn apply(&mut self, update: &Update) -> Result<ApplyStats, SessionError> {
        let seq = update.seq;
        let mut stats = ApplyStats {
            ops: update.ops.len(),
            ..ApplyStats::default()
        };
        for (op, delta) in update.ops.iter().enumerate() {
            match delta {
                DeltaOp::Root { record } => {
                    let mut parsed = self.codec.parse(record, 1, seq, op)?;
                    let Some((slot, bounds)) = parsed.pop() else {
                        return Err(SessionError::WrongNodeCount {
                            seq,
                            op,
                            expected: 1,
                            got: 0,
                        });
                    };
                    self.held.clear();
                    self.held.insert(NodeId::ROOT, &slot);
                    self.held.enter_cut(NodeId::ROOT, bounds);
                    stats.payload_bytes += record.len();
                }
                DeltaOp::Split { node, children } => {
                    self.split(*node, children, seq, op)?;
                    stats.splits += 1;
                    stats.payload_bytes += children.len();
                }
                DeltaOp::Merge { node } => {
                    self.merge(*node, seq, op)?;
                    stats.merges += 1;
                }
            }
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
        let parsed = self.codec.parse(children, 2, seq, op)?;
        let [(left_record, left_bounds), (right_record, right_bounds)] = <[_; 2]>::try_from(parsed)
            .map_err(|p: Vec<_>| SessionError::WrongNodeCount {
                seq,
                op,
                expected: 2,
                got: p.len(),
            })?;
        self.held.leave_cut(node);
        self.held.insert(left, &left_record);
        self.held.insert(right, &right_record);
        self.held.enter_cut(left, left_bounds);
        self.held.enter_cut(right, right_bounds);
        Ok(())
    }

    fn merge(&mut self, node: NodeId, seq: u64, op: usize) -> Result<(), SessionError> {
        if self.held.len() == 0 {
            return Err(SessionError::NoRoot { seq, op });
        }
        let [left, right] = self.children_of(node, seq, op)?;
        let Some(record) = self.held.record(node) else {
            return Err(SessionError::UnknownNode { seq, op, node });
        };
        if !(self.held.in_cut(left) && self.held.in_cut(right)) {
            return Err(SessionError::MergeChildrenNotInCut { seq, op, node });
        }
        // Held records were checked on arrival.
        let bounds = self.held_bounds(record, seq, op)?;
        for child in [left, right] {
            self.held.leave_cut(child);
            self.held.remove(child);
        }
        self.held.enter_cut(node, bounds);
        Ok(())
    }
}
