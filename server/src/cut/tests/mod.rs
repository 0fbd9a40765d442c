use std::collections::HashSet;
use std::sync::Arc;

use cas_protocol::NodeId;
use cas_protocol::msg::{Camera, DeltaOp, Update, View, ViewMode, cut_digest};
use cas_protocol::view::{MERGE_BELOW_PX, SPLIT_ABOVE_PX, ViewGeometry};

use super::synthetic::plane_model;
use super::*;

mod passes;

const DEPTH: u32 = 12;
const VIEWPORT: [u32; 2] = [640, 480];

fn model() -> Arc<ServedModel> {
    Arc::new(plane_model("plane", DEPTH, 16).unwrap())
}

pub(super) fn camera(eye: [f32; 3], target: [f32; 3]) -> Camera {
    Camera {
        eye,
        target,
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 1.0,
        near: 0.01,
        far: 100.0,
    }
}

fn view(seq: u32, camera: Camera) -> View {
    View {
        seq,
        camera,
        viewport_px: VIEWPORT,
        mode: ViewMode::ViewDependent,
        budget_bytes: None,
    }
}

/// An independent replay of the ops on a plain set, checking each op is applicable and that
/// records travel exactly when the client lacks them and draws them.
#[derive(Default)]
struct Replay {
    cut: HashSet<NodeId>,
    /// Ancestors of the cut held without a record.
    hollow: HashSet<NodeId>,
}

impl Replay {
    fn apply(&mut self, update: &Update, record_len: usize) {
        for op in &update.ops {
            match op {
                DeltaOp::Root { record } => {
                    self.cut = HashSet::from([NodeId::ROOT]);
                    self.hollow.clear();
                    match record {
                        Some(record) => assert_eq!(record.len(), record_len),
                        None => {
                            self.hollow.insert(NodeId::ROOT);
                        }
                    }
                }
                DeltaOp::Split {
                    node,
                    children,
                    elided,
                } => {
                    assert_eq!(children.len(), elided.records_sent() * record_len);
                    assert!(self.cut.remove(node), "split of {node:?} not in the cut");
                    let [a, b] = node.children().unwrap();
                    for (c, gone) in [(a, elided.left), (b, elided.right)] {
                        assert!(self.cut.insert(c));
                        if gone {
                            self.hollow.insert(c);
                        }
                    }
                }
                DeltaOp::Merge { node, record } => {
                    for c in node.children().unwrap() {
                        assert!(
                            self.cut.remove(&c),
                            "merge of {node:?}: {c:?} not in the cut"
                        );
                        self.hollow.remove(&c);
                    }
                    assert!(self.cut.insert(*node));
                    if let Some(record) = record {
                        assert_eq!(record.len(), record_len);
                        assert!(self.hollow.remove(node), "record of held {node:?}");
                    }
                }
            }
        }
        assert_eq!(update.cut_len as usize, self.cut.len());
        assert_eq!(update.cut_digest, cut_digest(self.cut.iter().copied()));
        assert!(
            self.cut.iter().all(|id| !self.hollow.contains(id)),
            "a node without its record left in the cut"
        );
    }
}

fn assert_mirrors(mirror: &CutMirror, replay: &Replay) {
    let ids: HashSet<NodeId> = mirror.cut_ids().collect();
    assert_eq!(ids.len(), mirror.cut_len(), "duplicate in the mirror");
    assert_eq!(ids, replay.cut);
    assert_eq!(mirror.digest(), cut_digest(ids));
}

/// The cut is in tree order and covers every leaf exactly once: at the deepest level the
/// ranges under consecutive cut nodes are adjacent and span the whole level.
fn assert_ordered_cover(mirror: &CutMirror) {
    let mut next_leaf = 1u64 << DEPTH;
    for id in mirror.cut_ids() {
        let shift = DEPTH - id.depth().unwrap();
        assert_eq!(id.0 << shift, next_leaf, "gap or overlap at {id:?}");
        next_leaf = (id.0 + 1) << shift;
    }
    assert_eq!(next_leaf, 1u64 << (DEPTH + 1));
}

/// The fixed point of §5.2.3: no visible inner node above 2 px; no sibling pair both culled
/// or below 1 px unless their parent would be split again.
fn assert_rules(mirror: &CutMirror, view: &View) {
    let model = mirror.model();
    let g = ViewGeometry::new(&view.camera, view.viewport_px);
    let mergeable = |index: u32| {
        let b = model.bounds(index);
        !g.visibility(b).is_visible() || g.largest_extent_px(b) < MERGE_BELOW_PX
    };
    let would_split = |index: u32| {
        let b = model.bounds(index);
        g.visibility(b).is_visible() && g.largest_extent_px(b) > SPLIT_ABOVE_PX
    };
    let cut: Vec<u32> = mirror.cut_indices().collect();
    for &index in &cut {
        if model.first_child(index).is_some() {
            assert!(
                !would_split(index),
                "node {:?} should have been split",
                model.node_id(index)
            );
        }
    }
    for pair in cut.windows(2) {
        let (l, r) = (pair[0], pair[1]);
        if model.parent(l).is_some() && model.parent(l) == model.parent(r) {
            let p = model.parent(l).unwrap();
            assert!(
                !(mergeable(l) && mergeable(r) && !would_split(p)),
                "{:?} and its sibling should have merged",
                model.node_id(l)
            );
        }
    }
}

#[test]
fn initial_cut_is_half_depth_in_tree_order() {
    let model = model();
    let (mirror, update) = CutMirror::new(Arc::clone(&model));
    assert_eq!(mirror.cut_len(), 1 << (DEPTH / 2));
    assert!(mirror.cut_ids().all(|id| id.depth() == Some(DEPTH / 2)));
    assert!(matches!(update.ops[0], DeltaOp::Root { .. }));
    assert_eq!(update.ops.len(), 1 + (1 << (DEPTH / 2)) - 1);
    let mut replay = Replay::default();
    replay.apply(&update, model.record_len());
    assert_mirrors(&mirror, &replay);
    assert_ordered_cover(&mirror);
}

#[test]
fn views_refine_to_the_fixed_point_and_the_replay_agrees() {
    let model = model();
    let (mut mirror, first) = CutMirror::new(Arc::clone(&model));
    let mut replay = Replay::default();
    replay.apply(&first, model.record_len());
    // Approach the plane at an angle, then back off: splits then merges.
    let distances = [4.0f32, 2.5, 1.5, 0.8, 0.5, 0.8, 2.0, 6.0];
    for (i, d) in distances.iter().enumerate() {
        let v = view(
            i as u32 + 1,
            camera([0.3 * d, -0.5 * d, *d], [0.2, 0.0, 0.0]),
        );
        let update = mirror.apply_view(&v).unwrap();
        assert!(update.converged);
        assert_eq!(update.view_seq, v.seq);
        replay.apply(&update, model.record_len());
        assert_mirrors(&mirror, &replay);
        assert_ordered_cover(&mirror);
        assert_rules(&mirror, &v);
        // Converged means a second identical view changes nothing.
        let again = mirror.apply_view(&v).unwrap();
        assert!(
            again.ops.is_empty(),
            "distance {d}: {} ops on a repeated view",
            again.ops.len()
        );
    }
}

#[test]
fn culled_regions_merge_as_high_as_possible() {
    let model = model();
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    // Close view of one corner: fine there, coarse elsewhere.
    let close = view(1, camera([0.8, 0.8, 0.3], [0.8, 0.8, 0.0]));
    mirror.apply_view(&close).unwrap();
    let refined = mirror.cut_len();
    // Looking away from the plane: every node is culled, so the cut folds back to the root.
    let away = view(2, camera([0.0, 0.0, 5.0], [0.0, 0.0, 10.0]));
    let update = mirror.apply_view(&away).unwrap();
    assert!(refined > 64, "{refined}");
    assert_eq!(mirror.cut_ids().collect::<Vec<_>>(), vec![NodeId::ROOT]);
    assert!(
        update
            .ops
            .iter()
            .all(|op| matches!(op, DeltaOp::Merge { .. }))
    );
    // From behind (normals face away): back-face culling folds it too.
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    mirror
        .apply_view(&view(1, camera([0.0, 0.0, -6.0], [0.0; 3])))
        .unwrap();
    assert_eq!(mirror.cut_len(), 1);
}

#[test]
fn budget_limits_payload_and_converges_over_updates() {
    let model = model();
    let split_bytes = 2 * model.record_len();
    let target = camera([0.0, 0.0, 0.7], [0.0; 3]);
    let (mut free, _) = CutMirror::new(Arc::clone(&model));
    free.apply_view(&view(1, target)).unwrap();
    let (mut mirror, first) = CutMirror::new(Arc::clone(&model));
    let mut replay = Replay::default();
    replay.apply(&first, model.record_len());
    let budget = 500u32;
    let mut updates = 0;
    loop {
        let mut v = view(updates + 1, target);
        v.budget_bytes = Some(budget);
        let update = mirror.apply_view(&v).unwrap();
        assert!(update.payload_bytes() <= budget as usize + split_bytes);
        replay.apply(&update, model.record_len());
        assert_mirrors(&mirror, &replay);
        updates += 1;
        if update.converged {
            break;
        }
        assert!(
            update.payload_bytes() >= budget as usize,
            "stopped early without reason"
        );
        assert!(updates < 1000);
    }
    assert!(
        updates > 3,
        "budget should take several updates, took {updates}"
    );
    let a: HashSet<NodeId> = mirror.cut_ids().collect();
    let b: HashSet<NodeId> = free.cut_ids().collect();
    assert_eq!(a, b, "budgeted refinement reaches the same cut");
}

#[test]
fn on_demand_changes_only_nodes_in_the_window() {
    let model = model();
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    let initial: Vec<NodeId> = mirror.cut_ids().collect();
    let cam = camera([0.0, 0.0, 1.2], [0.0; 3]);
    let window_px = [400, 100, 120, 90];
    let mut v = view(1, cam);
    v.mode = ViewMode::OnDemand { window_px };
    let update = mirror.apply_view(&v).unwrap();
    assert!(!update.ops.is_empty());
    let g = ViewGeometry::new(&cam, VIEWPORT);
    let touches =
        |id: NodeId| g.sphere_touches_window(model.bounds(model.index_of(id).unwrap()), window_px);
    for op in &update.ops {
        match op {
            DeltaOp::Split { node, .. } => assert!(touches(*node), "split {node:?} outside"),
            DeltaOp::Merge { node, .. } => {
                for c in node.children().unwrap() {
                    assert!(touches(c), "merge of {c:?} outside");
                }
            }
            DeltaOp::Root { .. } => panic!("root in a view update"),
        }
    }
    // Initial nodes away from the window are all still there.
    let now: HashSet<NodeId> = mirror.cut_ids().collect();
    let untouched = initial
        .iter()
        .filter(|id| !touches(**id))
        .collect::<Vec<_>>();
    assert!(!untouched.is_empty());
    assert!(untouched.iter().all(|id| now.contains(id)));
}

#[test]
fn resume_rebuilds_the_mirror_without_payload() {
    let model = model();
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    mirror
        .apply_view(&view(1, camera([0.5, 0.2, 0.9], [0.0; 3])))
        .unwrap();
    let mut held: Vec<NodeId> = mirror.cut_ids().collect();
    held.reverse(); // any order
    let hollow: Vec<NodeId> = mirror.hollow_ids().collect();
    assert!(!hollow.is_empty());
    let (resumed, update) = CutMirror::resume(Arc::clone(&model), &held, &hollow).unwrap();
    assert!(update.ops.is_empty());
    assert_eq!(update.payload_bytes(), 0);
    assert_eq!(update.cut_digest, mirror.digest());
    assert_eq!(
        resumed.cut_ids().collect::<Vec<_>>(),
        mirror.cut_ids().collect::<Vec<_>>()
    );
    let sorted = |ids: &mut dyn Iterator<Item = NodeId>| {
        let mut v: Vec<NodeId> = ids.collect();
        v.sort();
        v
    };
    assert_eq!(
        sorted(&mut resumed.hollow_ids()),
        sorted(&mut hollow.into_iter())
    );
    // Naming a cut node, a leaf or a stranger as held without a record is refused.
    let leaf = held[0];
    for bad in [held[1], leaf, NodeId(1 << 50)] {
        assert!(matches!(
            CutMirror::resume(Arc::clone(&model), &held, &[bad]),
            Err(CutError::HollowNotAncestor(_))
        ));
    }
}

#[test]
fn resume_refuses_bad_cuts() {
    let model = model();
    let resume = |cut: &[NodeId]| {
        CutMirror::resume(Arc::clone(&model), cut, &[])
            .map(|_| ())
            .unwrap_err()
    };
    assert_eq!(resume(&[]), CutError::EmptyCut);
    assert_eq!(resume(&[NodeId(0)]), CutError::UnknownNode(NodeId(0)));
    let beyond = NodeId(1 << (DEPTH + 1));
    assert_eq!(
        resume(&[NodeId(2), NodeId(3), beyond]),
        CutError::UnknownNode(beyond)
    );
    assert_eq!(
        resume(&[NodeId(2), NodeId(3), NodeId(3)]),
        CutError::DuplicateNode(NodeId(3))
    );
    assert_eq!(
        resume(&[NodeId(2), NodeId(3), NodeId(6)]),
        CutError::NotAntichain
    );
    assert!(matches!(
        resume(&[NodeId(2), NodeId(6)]),
        CutError::NotCovering(_)
    ));
    let too_many = vec![NodeId(1); model.node_count() + 1];
    assert!(matches!(resume(&too_many), CutError::TooManyNodes { .. }));
}

#[test]
fn bad_views_are_refused_and_change_nothing() {
    let model = model();
    let (mut mirror, _) = CutMirror::new(Arc::clone(&model));
    let before: Vec<NodeId> = mirror.cut_ids().collect();
    let mut v = view(1, camera([0.0, 0.0, 1.0], [0.0; 3]));
    v.camera.eye[0] = f32::NAN;
    assert!(matches!(mirror.apply_view(&v), Err(CutError::BadView(_))));
    v = view(1, camera([0.0, 0.0, 1.0], [0.0; 3]));
    v.viewport_px = [0, 0];
    assert!(matches!(mirror.apply_view(&v), Err(CutError::BadView(_))));
    assert_eq!(mirror.cut_ids().collect::<Vec<_>>(), before);
}
