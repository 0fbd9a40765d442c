//! View-dependent and on-demand refinement of a mirrored cut (§5.2.3, Fig 5.7(b)).
//!
//! One pass walks the cut left to right, testing each node with the shared view math:
//! - culled (frustum sphere γσ_p¹ or normal cone γσ_n¹) or smaller than 1 px: mergeable;
//! - visible, over 2 px and not a leaf: a split candidate, pushed on a max-heap by α¹.
//!
//! The output cut is built as a stack, so when a right child lands next to its left sibling and
//! both are mergeable they fold into their parent, and the parent may fold again with its own
//! sibling: culled siblings merge as high as possible within one update (the thesis merges one
//! level per frame; this reaches its fixed point at once). A pair never merges into a parent
//! that would be split right away, which keeps the cut from oscillating between updates.
//!
//! Splits then come off the heap, largest screen error first; each split's children are tested
//! and pushed back if they need splitting too. A byte budget stops the heap early
//! (`converged = false`) and the next View continues where this one stopped. On-demand mode
//! leaves every node whose projected sphere misses the window as it is.

use cas_protocol::frame::MAX_FRAME_BYTES;
use cas_protocol::msg::{DeltaOp, Update, View, ViewMode, cut_digest_term};
use cas_protocol::view::{NodeBounds, Refinement, ViewGeometry};

use super::ServedModel;
use super::mirror::{CutEntry, CutError, CutMirror, SplitCandidate};

/// Payload one update may carry whatever the client's budget: half a frame, so an update
/// always fits the framing limit with room for its ids.
pub const MAX_UPDATE_PAYLOAD_BYTES: usize = MAX_FRAME_BYTES / 2;

/// Test outcome of one node for one view.
#[derive(Clone, Copy, Debug)]
struct Verdict {
    mergeable: bool,
    /// α¹ when the node is visible and above the split threshold (leaf or not).
    wants_split: Option<f32>,
}

/// The view as the pass needs it.
struct Scope {
    geometry: ViewGeometry,
    window_px: Option<[u32; 4]>,
}

impl Scope {
    #[inline]
    fn judge(&self, b: &NodeBounds) -> Verdict {
        if !self.in_window(b) {
            // Outside the refinement window a node is frozen: neither merged nor split.
            return Verdict {
                mergeable: false,
                wants_split: None,
            };
        }
        match self.geometry.refinement(b) {
            Refinement::Culled | Refinement::Small => Verdict {
                mergeable: true,
                wants_split: None,
            },
            Refinement::Keep => Verdict {
                mergeable: false,
                wants_split: None,
            },
            Refinement::Large { alpha_px } => Verdict {
                mergeable: false,
                wants_split: Some(alpha_px),
            },
        }
    }

    #[inline]
    fn in_window(&self, b: &NodeBounds) -> bool {
        self.window_px
            .is_none_or(|w| self.geometry.sphere_touches_window(b, w))
    }
}

impl CutMirror {
    /// Refines the cut for `view` and returns the Update that carries the client's cut to
    /// the same state. The view is validated first; nothing changes when it is refused.
    pub fn apply_view(&mut self, view: &View) -> Result<Update, CutError> {
        view.validate()?;
        let scope = Scope {
            geometry: ViewGeometry::new(&view.camera, view.viewport_px),
            window_px: match view.mode {
                ViewMode::ViewDependent => None,
                ViewMode::OnDemand { window_px } => Some(window_px),
            },
        };
        let budget = view.budget_bytes.map_or(MAX_UPDATE_PAYLOAD_BYTES, |b| {
            (b as usize).min(MAX_UPDATE_PAYLOAD_BYTES)
        });
        let model = std::sync::Arc::clone(&self.model);
        let mut ops = Vec::new();
        self.merge_pass(&model, &scope, &mut ops);
        let converged = self.split_from_heap(&model, &scope, budget, &mut ops);
        if self.split_nodes.is_empty() {
            std::mem::swap(&mut self.cut, &mut self.next);
        } else {
            self.rebuild_with_splits(&model);
        }
        Ok(self.make_update(view.seq, ops, converged))
    }

    /// The left-to-right pass: merges on the output stack, split wishes onto the heap.
    fn merge_pass(&mut self, model: &ServedModel, scope: &Scope, ops: &mut Vec<DeltaOp>) {
        self.next.clear();
        self.heap.clear();
        self.split_nodes.clear();
        for i in 0..self.cut.len() {
            let mut entry = self.cut[i];
            let verdict = scope.judge(model.bounds(entry.index));
            entry.mergeable = verdict.mergeable;
            entry.candidate = false;
            if let Some(alpha) = verdict.wants_split
                && model.first_child(entry.index).is_some()
            {
                entry.candidate = true;
                self.heap.push(SplitCandidate {
                    alpha_bits: alpha.to_bits(),
                    index: entry.index,
                });
            }
            self.next.push(entry);
            if entry.mergeable && entry.id.0 & 1 == 1 {
                self.fold_up(model, scope, ops);
            }
        }
    }

    /// While the top two entries are mergeable siblings (left then right), replace them with
    /// their parent.
    fn fold_up(&mut self, model: &ServedModel, scope: &Scope, ops: &mut Vec<DeltaOp>) {
        while let [.., left, right] = self.next[..] {
            let is_pair = right.id.0 & 1 == 1 && left.id.0 == right.id.0 ^ 1;
            if !(is_pair && left.mergeable && right.mergeable) {
                return;
            }
            let Some(parent) = model.parent(right.index) else {
                return;
            };
            let parent_bounds = model.bounds(parent);
            let parent_refinement = scope.geometry.refinement(parent_bounds);
            if matches!(parent_refinement, Refinement::Large { .. }) {
                return;
            }
            let parent_id = model.node_id(parent);
            self.next.truncate(self.next.len() - 2);
            self.digest = self
                .digest
                .wrapping_sub(cut_digest_term(left.id))
                .wrapping_sub(cut_digest_term(right.id))
                .wrapping_add(cut_digest_term(parent_id));
            ops.push(DeltaOp::Merge { node: parent_id });
            let mut entry = CutEntry::new(parent_id, parent);
            entry.mergeable = parent_refinement.is_mergeable() && scope.in_window(parent_bounds);
            self.next.push(entry);
        }
    }

    /// Splits by largest α¹ first until the heap is empty (converged) or the payload reached
    /// the budget (at least one split per update, so even a tiny budget makes progress).
    fn split_from_heap(
        &mut self,
        model: &ServedModel,
        scope: &Scope,
        budget_bytes: usize,
        ops: &mut Vec<DeltaOp>,
    ) -> bool {
        let mut payload_bytes = 0usize;
        while let Some(candidate) = self.heap.pop() {
            let Some(fc) = model.first_child(candidate.index) else {
                continue;
            };
            if payload_bytes >= budget_bytes && !self.split_nodes.is_empty() {
                self.heap.push(candidate);
                return false;
            }
            let children = model.sibling_records(fc);
            payload_bytes += children.len();
            self.digest = self
                .digest
                .wrapping_sub(cut_digest_term(model.node_id(candidate.index)))
                .wrapping_add(cut_digest_term(model.node_id(fc)))
                .wrapping_add(cut_digest_term(model.node_id(fc + 1)));
            ops.push(DeltaOp::Split {
                node: model.node_id(candidate.index),
                children: children.to_vec(),
            });
            self.split_nodes.push(candidate.index);
            for child in [fc, fc + 1] {
                if let Some(alpha) = scope.judge(model.bounds(child)).wants_split
                    && model.first_child(child).is_some()
                {
                    self.heap.push(SplitCandidate {
                        alpha_bits: alpha.to_bits(),
                        index: child,
                    });
                }
            }
        }
        true
    }

    /// Writes `next` back into `cut` in tree order, replacing every split node by its
    /// (possibly further split) children.
    fn rebuild_with_splits(&mut self, model: &ServedModel) {
        self.split_nodes.sort_unstable();
        self.cut.clear();
        for i in 0..self.next.len() {
            let entry = self.next[i];
            if !entry.candidate || self.split_nodes.binary_search(&entry.index).is_err() {
                self.cut.push(entry);
                continue;
            }
            self.expand_stack.clear();
            self.expand_stack.push(entry.index);
            while let Some(index) = self.expand_stack.pop() {
                match model.first_child(index) {
                    Some(fc) if self.split_nodes.binary_search(&index).is_ok() => {
                        self.expand_stack.extend([fc + 1, fc]);
                    }
                    _ => self.cut.push(CutEntry::new(model.node_id(index), index)),
                }
            }
        }
    }
}
