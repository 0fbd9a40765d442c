//! View-dependent and on-demand refinement of a mirrored cut (§5.2.3, Fig 5.7(b)).
//!
//! One pass walks the cut left to right, in place, testing each node with the shared view math
//! (skipping the nodes whose verdict the camera has not moved far enough to change, see
//! [`super::coherence`]):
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

use cas_protocol::NodeId;
use cas_protocol::frame::MAX_FRAME_BYTES;
use cas_protocol::msg::{DeltaOp, Update, View, ViewMode, cut_digest_term};
use cas_protocol::view::{Decision, NodeBounds, Refinement, ViewGeometry};

use super::ServedModel;
use super::coherence::{Check, Margins, large_margins, retest_back_face, verdict_margins};
use super::entry::CutEntry;
use super::mirror::{CutError, CutMirror, Expansion, SplitCandidate};
use super::prefetch::prefetch;

/// How many entries ahead the pass asks for the culling data of a node it will test: enough
/// for a miss to memory to land before the pass gets there, few enough that the lines are
/// still cached when it does.
const PREFETCH_AHEAD: usize = 32;

/// Entries a buffer keeps whatever the last update used (16 K cut entries: 192 KB).
const KEEP_ENTRIES: usize = 16 << 10;

/// Payload one update may carry whatever the client's budget: half a frame, so an update
/// always fits the framing limit with room for its ids.
pub const MAX_UPDATE_PAYLOAD_BYTES: usize = MAX_FRAME_BYTES / 2;

/// The view as the pass needs it.
struct Scope {
    geometry: ViewGeometry,
    window_px: Option<[u32; 4]>,
    /// The coherence epoch of this update when unchanged nodes may be skipped: view-dependent
    /// mode only (a window freezes nodes whatever their margins say).
    epoch: Option<u8>,
}

impl Scope {
    /// α¹ of a node that is visible, inside the window and above the split threshold.
    #[inline]
    fn wants_split(&self, b: &NodeBounds) -> Option<f32> {
        if !self.in_window(b) {
            return None;
        }
        match self.geometry.refinement(b) {
            Refinement::Large { alpha_px } => Some(alpha_px),
            _ => None,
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
        let geometry = ViewGeometry::new(&view.camera, view.viewport_px);
        let window_px = match view.mode {
            ViewMode::ViewDependent => None,
            ViewMode::OnDemand { window_px } => Some(window_px),
        };
        let epoch =
            (window_px.is_none() && !self.full_pass).then(|| self.coherence.begin(&geometry));
        let scope = Scope {
            geometry,
            window_px,
            epoch,
        };
        let budget = view.budget_bytes.map_or(MAX_UPDATE_PAYLOAD_BYTES, |b| {
            (b as usize).min(MAX_UPDATE_PAYLOAD_BYTES)
        });
        let model = std::sync::Arc::clone(&self.model);
        let mut ops = Vec::new();
        self.merge_pass(&model, &scope, &mut ops);
        let mut merged = std::mem::take(&mut self.merged);
        self.attach_merge_records(&mut ops, &merged);
        merged.clear();
        self.merged = merged;
        let converged = self.split_from_heap(&model, &scope, budget, &mut ops);
        if !self.split_nodes.is_empty() {
            let order = self.split_nodes.clone();
            self.split_nodes.sort_unstable();
            let sorted = std::mem::take(&mut self.split_nodes);
            self.elide_split_records(&mut ops, &order, &sorted);
            self.split_nodes = sorted;
            self.rebuild_with_splits(&model);
        }
        self.trim_buffers();
        Ok(self.make_update(view.seq, ops, converged))
    }

    /// The left-to-right pass, in place: `cut[..top]` is the output stack (merges only shrink
    /// it, so it never overtakes the read position), split wishes go onto the heap. A node
    /// whose verdict the camera motion since its last test cannot have changed keeps it
    /// ([`super::coherence`]) and, while nothing before it merged, is not even written back.
    fn merge_pass(&mut self, model: &ServedModel, scope: &Scope, ops: &mut Vec<DeltaOp>) {
        self.heap.clear();
        self.split_nodes.clear();
        self.merged.clear();
        self.candidate_pos.clear();
        // Cleared here too (not only by the rebuild) so their lengths are this update's.
        self.expanded.clear();
        self.expansions.clear();
        self.tested = 0;
        let mut top = 0usize;
        let look_ahead = model.culling_outgrows_cache();
        for i in 0..self.cut.len() {
            // Entries past `i` are not yet overwritten (the stack top never passes `i`).
            if look_ahead
                && let Some(ahead) = self.cut.get(i + PREFETCH_AHEAD)
                && (scope.epoch.is_none() || self.coherence.check(ahead) != Check::Holds)
            {
                prefetch(model.bounds(ahead.index));
            }
            let mut entry = self.cut[i];
            let check = match scope.epoch {
                Some(_) => self.coherence.check(&entry),
                None => Check::Test,
            };
            let rewritten = match check {
                Check::Holds => false,
                // A right child whose parent is large also relies on the parent's margins.
                Check::EyeOnly { view_left }
                    if !entry.parent_large()
                        && self.retest_back_face(model, scope, &mut entry, view_left) =>
                {
                    true
                }
                Check::EyeOnly { .. } | Check::Test => {
                    self.judge_entry(model, scope, &mut entry, top);
                    true
                }
            };
            self.tested += usize::from(rewritten);
            if rewritten || top != i {
                self.cut[top] = entry;
            }
            top += 1;
            if entry.mergeable() && entry.is_right_child() {
                top = self.fold_up(model, scope, top, ops);
            }
        }
        self.cut.truncate(top);
    }

    /// Tests one cut node: its verdict, its split wish onto the heap, and the margin that lets
    /// later updates skip it.
    #[inline]
    fn judge_entry(
        &mut self,
        model: &ServedModel,
        scope: &Scope,
        entry: &mut CutEntry,
        position: usize,
    ) {
        let b = model.bounds(entry.index);
        let leaf = entry.is_leaf();
        entry.clear_margins();
        entry.set_parent_large(false);
        if !scope.in_window(b) {
            // Outside the refinement window a node is frozen: neither merged nor split.
            entry.set_mergeable(false);
            return;
        }
        let decision = scope.geometry.decide(b);
        entry.set_mergeable(decision.refinement.is_mergeable());
        if let Refinement::Large { alpha_px } = decision.refinement
            && !leaf
        {
            self.candidate_pos.push(position as u32);
            // The split reads the node's children after the pass.
            model.prefetch_first_child(entry.index);
            self.heap.push(SplitCandidate {
                alpha_bits: alpha_px.to_bits(),
                index: entry.index,
                fresh: false,
            });
        }
        if let Some(epoch) = scope.epoch {
            let pivot = self.coherence.pivot();
            let m = verdict_margins(&scope.geometry, pivot, b, leaf, &decision);
            entry.set_margins(epoch, m);
        }
    }

    /// An entry whose view verdicts hold but whose eye moved past its back-face margin: when
    /// the back-face test alone says the same as before, the verdict stands and the entry takes
    /// margins measured from this pose (true); otherwise nothing changes (false) and the entry
    /// needs its whole test. Culled with a finite eye margin means culled by the back face
    /// (frustum culls and small nodes do not depend on the eye).
    #[inline]
    fn retest_back_face(
        &self,
        model: &ServedModel,
        scope: &Scope,
        entry: &mut CutEntry,
        view_left: f32,
    ) -> bool {
        // No epoch in on-demand mode or a full pass: nothing is skipped there.
        let Some(epoch) = scope.epoch else {
            return false;
        };
        let b = model.bounds(entry.index);
        let was_culled = entry.mergeable();
        match retest_back_face(&scope.geometry, b, was_culled, view_left, entry.dist()) {
            Some(m) => {
                entry.set_margins(epoch, m);
                true
            }
            None => false,
        }
    }

    /// While the top two entries of the stack `cut[..top]` are mergeable siblings (left then
    /// right), replaces them with their parent, unless the parent is large (it would be split
    /// again at once). Returns the new top.
    fn fold_up(
        &mut self,
        model: &ServedModel,
        scope: &Scope,
        mut top: usize,
        ops: &mut Vec<DeltaOp>,
    ) -> usize {
        while top >= 2 {
            let (left, right) = (self.cut[top - 2], self.cut[top - 1]);
            let is_pair = right.is_right_child() && left.index + 1 == right.index;
            if !(is_pair && left.mergeable() && right.mergeable()) || right.parent_large() {
                break;
            }
            let Some(parent) = model.parent(right.index) else {
                break;
            };
            let parent_bounds = model.bounds(parent);
            let decision = scope.geometry.decide(parent_bounds);
            if matches!(decision.refinement, Refinement::Large { .. }) {
                self.remember_parent_large(model, scope, top - 1, parent_bounds, &decision);
                break;
            }
            // Heap ids: the pair is 2p and 2p + 1, so one lookup names all three.
            let left_id = model.node_id(left.index);
            let parent_id = NodeId(left_id.0 >> 1);
            top -= 2;
            self.digest = self
                .digest
                .wrapping_sub(cut_digest_term(left_id))
                .wrapping_sub(cut_digest_term(NodeId(left_id.0 | 1)))
                .wrapping_add(cut_digest_term(parent_id));
            ops.push(DeltaOp::merge(parent_id));
            self.merged.push(parent);
            let mut entry = CutEntry::new(parent, false);
            entry.set_mergeable(
                decision.refinement.is_mergeable() && scope.in_window(parent_bounds),
            );
            self.cut[top] = entry;
            top += 1;
        }
        top
    }

    /// `cut[right]` is a mergeable right child whose parent is large: marks it so that, while
    /// both its own verdict and the parent's hold, later passes do not test the parent again.
    /// The right child's margin is re-measured against this pose and narrowed to the parent's.
    fn remember_parent_large(
        &mut self,
        model: &ServedModel,
        scope: &Scope,
        right: usize,
        parent_bounds: &NodeBounds,
        parent: &Decision,
    ) {
        let Some(epoch) = scope.epoch else {
            return;
        };
        let pivot = self.coherence.pivot();
        let parent_margins = large_margins(&scope.geometry, pivot, parent_bounds, parent);
        let Some(right) = self.cut.get_mut(right) else {
            return;
        };
        if parent_margins == Margins::NONE {
            return;
        }
        let own = if right.epoch == epoch {
            right.margins()
        } else {
            let b = model.bounds(right.index);
            let decision = scope.geometry.decide(b);
            if !decision.refinement.is_mergeable() {
                return;
            }
            verdict_margins(&scope.geometry, pivot, b, right.is_leaf(), &decision)
        };
        let both = own.and(parent_margins);
        if both == Margins::NONE {
            return;
        }
        right.set_margins(epoch, both);
        right.set_parent_large(true);
    }

    /// Gives back what one large update left in the buffers: a session's first update on a
    /// big model splits hundreds of thousands of nodes, and its scratch buffers would keep that
    /// size (~8 MB on autzen-full) for the session's life, as would the cut after the client
    /// zooms out. A buffer keeps twice what this update used, and at least [`KEEP_ENTRIES`],
    /// so steady updates never reallocate.
    fn trim_buffers(&mut self) {
        /// Each of these buffers still holds what this update put in it.
        fn trim<T>(v: &mut Vec<T>) {
            if v.capacity() > KEEP_ENTRIES.max(4 * v.len()) {
                v.shrink_to(KEEP_ENTRIES.max(2 * v.len()));
            }
        }
        trim(&mut self.cut);
        trim(&mut self.expanded);
        trim(&mut self.expansions);
        trim(&mut self.split_nodes);
        trim(&mut self.merged);
        self.hollow.trim(KEEP_ENTRIES / 16);
        trim(&mut self.candidate_pos);
        trim(&mut self.expand_stack);
        // The heap now holds what a budget left over; its peak was at most that plus the
        // pass's candidates and this update's splits (two children pushed per split).
        let used = self.heap.len() + self.candidate_pos.len() + 2 * self.split_nodes.len();
        if self.heap.capacity() > KEEP_ENTRIES.max(4 * used) {
            self.heap.shrink_to(KEEP_ENTRIES.max(2 * used));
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
        // Records the merge pass attached count against the budget too.
        let mut payload_bytes: usize = ops
            .iter()
            .map(|op| match op {
                DeltaOp::Merge {
                    record: Some(record),
                    ..
                } => record.len(),
                _ => 0,
            })
            .sum();
        let elides = self.elides();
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
            if candidate.fresh && elides {
                // Its own record, counted when its parent split, is elided now.
                payload_bytes = payload_bytes.saturating_sub(model.record_len());
            }
            // Heap ids: the children of n are 2n and 2n + 1.
            let id = model.node_id(candidate.index);
            self.digest = self
                .digest
                .wrapping_sub(cut_digest_term(id))
                .wrapping_add(cut_digest_term(NodeId(id.0 << 1)))
                .wrapping_add(cut_digest_term(NodeId((id.0 << 1) | 1)));
            ops.push(DeltaOp::split(id, children.to_vec()));
            self.split_nodes.push(candidate.index);
            for child in [fc, fc + 1] {
                if let Some(alpha) = scope.wants_split(model.bounds(child))
                    && model.first_child(child).is_some()
                {
                    self.heap.push(SplitCandidate {
                        alpha_bits: alpha.to_bits(),
                        index: child,
                        fresh: true,
                    });
                }
            }
            // The next split's reads, while this one's op is built.
            if let Some(next) = self.heap.peek()
                && let Some(next_fc) = model.first_child(next.index)
            {
                model.prefetch_children(next_fc);
            }
        }
        true
    }

    /// Rewrites the cut in tree order with every split node replaced by its (possibly further
    /// split) children, in place: the expansions are built in the small `expanded` buffer, then the
    /// cut grows by what they add and its runs move right, last run first. Only the heap's
    /// entries can have been split, and a candidate is never folded away (it is not
    /// mergeable), so the runs between candidates move whole. In place rather than through a
    /// second cut-sized buffer: the server holds one cut per client, and a second copy of each
    /// doubled the memory every update streams through.
    fn rebuild_with_splits(&mut self, model: &ServedModel) {
        self.split_nodes.sort_unstable();
        self.expanded.clear();
        self.expansions.clear();
        for k in 0..self.candidate_pos.len() {
            let pos = self.candidate_pos[k] as usize;
            let Some(&entry) = self.cut.get(pos) else {
                continue;
            };
            if self.split_nodes.binary_search(&entry.index).is_err() {
                continue;
            }
            let start = self.expanded.len();
            self.expand_stack.clear();
            self.expand_stack.push(entry.index);
            while let Some(index) = self.expand_stack.pop() {
                let first_child = model.first_child(index);
                match first_child {
                    Some(fc) if self.split_nodes.binary_search(&index).is_ok() => {
                        self.expand_stack.extend([fc + 1, fc]);
                    }
                    _ => self
                        .expanded
                        .push(CutEntry::new(index, first_child.is_none())),
                }
            }
            self.expansions.push(Expansion {
                pos: pos as u32,
                start: start as u32,
                len: (self.expanded.len() - start) as u32,
            });
        }
        // Each expansion replaces one entry.
        let added = self.expanded.len() - self.expansions.len();
        let old_len = self.cut.len();
        self.cut.resize(old_len + added, CutEntry::new(0, false));
        let (mut read_end, mut write_end) = (old_len, old_len + added);
        for e in self.expansions.iter().rev() {
            let (pos, start, len) = (e.pos as usize, e.start as usize, e.len as usize);
            let run = read_end - (pos + 1);
            self.cut.copy_within(pos + 1..read_end, write_end - run);
            write_end -= run;
            self.cut[write_end - len..write_end]
                .copy_from_slice(&self.expanded[start..start + len]);
            write_end -= len;
            read_end = pos;
        }
        debug_assert_eq!(read_end, write_end, "the runs before the first split stay");
    }
}
