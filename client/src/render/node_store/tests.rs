use cas_protocol::{NodeId, SpNode};
use glam::{Vec2, Vec3};

use super::*;

fn node(x: f32) -> SpNode {
    SpNode {
        mu_p: Vec3::new(x, 0.0, 0.0),
        frame_p: [Vec3::X, Vec3::Y, Vec3::Z],
        sigma_p: Vec3::new(0.3, 0.2, 0.01),
        frame_n: [Vec3::X, Vec3::Y, Vec3::Z],
        sigma_n: Vec2::new(0.1, 0.05),
        color: None,
    }
}

#[test]
fn slots_are_reused_lowest_first_and_only_changes_are_dirty() {
    let mut store = NodeStore::new();
    for i in 0..4u64 {
        assert_eq!(store.insert(NodeId(4 + i), &node(i as f32)), Ok(i as Slot));
    }
    assert_eq!(store.take_dirty(), vec![0, 1, 2, 3]);
    assert_eq!(store.remove(NodeId(6)), Some(2));
    assert_eq!(store.remove(NodeId(5)), Some(1));
    assert_eq!(store.remove(NodeId(5)), None);
    // A split: two children take the lowest free slots, nothing else is touched.
    assert_eq!(store.insert(NodeId(12), &node(9.0)), Ok(1));
    assert_eq!(store.insert(NodeId(13), &node(9.5)), Ok(2));
    assert_eq!(store.take_dirty(), vec![1, 2]);
    assert_eq!(store.len(), 4);
    assert_eq!(store.slot_count(), 4);
    assert_eq!(store.gpu_record(1).mu_p, [9.0, 0.0, 0.0]);
    assert_eq!(store.slot_of(NodeId(13)), Some(2));
}

#[test]
fn removed_slots_upload_as_empty_and_non_finite_nodes_are_refused() {
    let mut store = NodeStore::new();
    store.insert(NodeId(1), &node(0.0)).expect("insert");
    store.take_dirty();
    store.remove(NodeId(1));
    assert_eq!(store.take_dirty(), vec![0]);
    assert_eq!(store.gpu_record(0).flags, 0);
    let mut bad = node(0.0);
    bad.sigma_p.x = f32::NAN;
    assert_eq!(
        store.insert(NodeId(2), &bad),
        Err(StoreError::NonFinite(NodeId(2)))
    );
    assert!(store.is_empty());
}

#[test]
fn sync_with_keeps_existing_slots() {
    let mut store = NodeStore::new();
    let nodes: Vec<(NodeId, SpNode)> = (0..5).map(|i| (NodeId(8 + i), node(i as f32))).collect();
    assert!(
        store
            .sync_with(nodes.iter().map(|(id, n)| (*id, n)))
            .is_empty()
    );
    store.take_dirty();
    let kept = store.slot_of(NodeId(10));
    let next: Vec<(NodeId, SpNode)> = vec![(NodeId(10), node(2.0)), (NodeId(30), node(7.0))];
    assert!(
        store
            .sync_with(next.iter().map(|(id, n)| (*id, n)))
            .is_empty()
    );
    assert_eq!(store.slot_of(NodeId(10)), kept);
    assert_eq!(store.len(), 2);
    // Four removals and one insert into a freed slot: five dirty slots, none for node 10.
    let dirty = store.take_dirty();
    assert_eq!(dirty.len(), 4);
    assert!(!dirty.contains(&kept.expect("kept")));
}
