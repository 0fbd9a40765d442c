use cas_protocol::NodeId;
use cas_protocol::msg::{Camera, ClientMsg, DeltaOp, ModelInfo, Update, cut_digest};
use cas_protocol::quant::ModelKind;

use super::*;
use crate::test_fixtures::{plane_info, plane_record};

fn info() -> ModelInfo {
    plane_info("test", ModelKind::Statistical, 15, 3, 64)
}

/// A record of a node at `x` on the z = 0 plane, facing +z.
fn record(x: f32) -> Vec<u8> {
    plane_record(x)
}

fn pair() -> Vec<u8> {
    [record(-0.5), record(0.5)].concat()
}

fn split(n: u64) -> DeltaOp {
    DeltaOp::split(NodeId(n), pair())
}

/// An update whose length and digest are those of `cut`.
fn update(seq: u64, ops: Vec<DeltaOp>, cut: &[u64]) -> Update {
    Update {
        seq,
        view_seq: 0,
        ops,
        cut_len: cut.len() as u32,
        cut_digest: cut_digest(cut.iter().map(|&n| NodeId(n))),
        converged: true,
    }
}

fn started() -> ClientSession {
    let mut s = ClientSession::new(info());
    s.apply(&update(
        0,
        vec![
            DeltaOp::Root {
                record: Some(record(0.0)),
            },
            split(1),
            split(2),
        ],
        &[4, 5, 3],
    ))
    .unwrap();
    s
}

/// No node below another, and together they cover the tree (their 2^−depth sum to 1).
fn assert_valid_cut(cut: &[u64]) {
    let depth = |n: u64| NodeId(n).depth().unwrap();
    let cover: f64 = cut.iter().map(|&n| 0.5f64.powi(depth(n) as i32)).sum();
    assert!((cover - 1.0).abs() < 1e-12, "{cut:?} covers {cover}");
    for &a in cut {
        for &b in cut {
            assert!(
                a == b || depth(b) <= depth(a) || b >> (depth(b) - depth(a)) != a,
                "{a} above {b}"
            );
        }
    }
}

fn cut_ids(s: &ClientSession) -> Vec<u64> {
    let mut ids: Vec<u64> = s.cut().map(|(id, _)| id.0).collect();
    ids.sort_unstable();
    ids
}

#[test]
fn applies_root_splits_and_merges() {
    let mut s = started();
    assert_eq!(cut_ids(&s), vec![3, 4, 5]);
    assert_eq!(s.held_len(), 5, "cut plus ancestors 1 and 2");
    assert_eq!(s.record(NodeId(5)), Some(&record(0.5)[..]));
    let stats = s
        .apply(&update(
            1,
            vec![DeltaOp::merge(NodeId(2)), split(3)],
            &[2, 6, 7],
        ))
        .unwrap();
    assert_eq!(
        (stats.splits, stats.merges, stats.payload_bytes),
        (1, 1, 2 * s.record_len())
    );
    assert_eq!(cut_ids(&s), vec![2, 6, 7]);
    assert_eq!(s.held_len(), 5, "4 and 5 dropped, 6 and 7 held");
    assert!(s.record(NodeId(4)).is_none());
    let Some(ClientMsg::Resume { model, mut cut, .. }) = s.resume_request() else {
        panic!()
    };
    cut.sort_unstable();
    assert_eq!(
        (model.as_str(), cut),
        ("test", vec![NodeId(2), NodeId(6), NodeId(7)])
    );
    // Root starts over.
    s.apply(&update(
        2,
        vec![DeltaOp::Root {
            record: Some(record(0.0)),
        }],
        &[1],
    ))
    .unwrap();
    assert_eq!((cut_ids(&s), s.held_len()), (vec![1], 1));
}

#[test]
fn digest_and_length_mismatches_are_reported() {
    let mut s = started();
    let mut u = update(1, vec![split(3)], &[4, 5, 6, 7]);
    u.cut_digest ^= 1;
    assert!(matches!(
        s.apply(&u),
        Err(SessionError::DigestMismatch { .. })
    ));
    let mut s = started();
    let mut u = update(1, vec![split(3)], &[4, 5, 6, 7]);
    u.cut_len = 3;
    assert!(matches!(
        s.apply(&u),
        Err(SessionError::CutLenMismatch {
            local: 4,
            server: 3,
            ..
        })
    ));
}

#[test]
fn hostile_ops_are_refused_with_typed_errors() {
    type Case = (Vec<DeltaOp>, fn(&SessionError) -> bool);
    let cases: Vec<Case> = vec![
        (vec![split(6)], |e| {
            matches!(
                e,
                SessionError::UnknownNode {
                    node: NodeId(6),
                    ..
                }
            )
        }),
        (vec![split(2)], |e| {
            matches!(e, SessionError::SplitNotInCut { .. })
        }),
        (vec![split(0)], |e| {
            matches!(e, SessionError::BadNodeId { .. })
        }),
        // Node 12 is on the model's deepest level: it has no children.
        (vec![split(3), split(6), split(12)], |e| {
            matches!(
                e,
                SessionError::BadNodeId {
                    node: NodeId(12),
                    op: 2,
                    ..
                }
            )
        }),
        (vec![DeltaOp::merge(NodeId(1))], |e| {
            matches!(e, SessionError::MergeChildrenNotInCut { .. })
        }),
        (vec![DeltaOp::merge(NodeId(3))], |e| {
            matches!(e, SessionError::MergeChildrenNotInCut { .. })
        }),
        (vec![DeltaOp::merge(NodeId(6))], |e| {
            matches!(e, SessionError::UnknownNode { .. })
        }),
        (vec![DeltaOp::split(NodeId(3), vec![0; 5])], |e| {
            matches!(e, SessionError::WrongRecordLength { got: 5, .. })
        }),
        (
            vec![DeltaOp::Root {
                record: Some(vec![1, 2]),
            }],
            |e| matches!(e, SessionError::WrongRecordLength { .. }),
        ),
        // σ_p class 0xfff is outside the one-entry codebook.
        (vec![DeltaOp::split(NodeId(3), vec![0xff; 26])], |e| {
            matches!(e, SessionError::BadRecord { .. })
        }),
    ];
    for (i, (ops, expected)) in cases.into_iter().enumerate() {
        let mut s = started();
        let err = s.apply(&update(1, ops, &[4, 5, 3])).unwrap_err();
        assert!(expected(&err), "case {i}: {err}");
        // Whatever failed, the local cut is still a valid cut of the tree.
        let cut = cut_ids(&s);
        assert_valid_cut(&cut);
        assert_eq!(
            s.digest(),
            cut_digest(cut.iter().map(|&n| NodeId(n))),
            "case {i}"
        );
    }
    let mut empty = ClientSession::new(info());
    assert!(matches!(
        empty.apply(&update(0, vec![split(1)], &[])),
        Err(SessionError::NoRoot { .. })
    ));
}

#[test]
fn held_set_cannot_outgrow_the_model() {
    let mut small = info();
    small.nodes = 3;
    let mut s = ClientSession::new(small);
    s.apply(&update(
        0,
        vec![
            DeltaOp::Root {
                record: Some(record(0.0)),
            },
            split(1),
        ],
        &[2, 3],
    ))
    .unwrap();
    let err = s.apply(&update(1, vec![split(2)], &[4, 5, 3])).unwrap_err();
    assert!(matches!(err, SessionError::TooManyNodes { nodes: 3, .. }));
}

#[test]
fn visible_nodes_follow_the_camera() {
    let s = started();
    let camera = |eye: [f32; 3]| Camera {
        eye,
        target: [0.0; 3],
        up: [0.0, 1.0, 0.0],
        fov_y_rad: 1.0,
        near: 0.01,
        far: 100.0,
    };
    let front = s.visible_nodes(&camera([0.0, 0.0, 3.0]), [256, 256]);
    assert_eq!(front.nodes.len(), 3);
    assert_eq!(front.culled, 0);
    assert!(front.nodes.iter().all(|n| n.points >= 1));
    assert_eq!(
        front.points_to_generate,
        front.nodes.iter().map(|n| u64::from(n.points)).sum()
    );
    assert_eq!(
        front.points_to_generate,
        s.points_to_generate(&camera([0.0, 0.0, 3.0]), [256, 256])
    );
    // From behind the plane every node faces away.
    let back = s.visible_nodes(&camera([0.0, 0.0, -3.0]), [256, 256]);
    assert_eq!(
        (back.nodes.len(), back.culled, back.points_to_generate),
        (0, 3, 0)
    );
}

#[test]
fn sessions_of_one_model_share_decoder_tables() {
    // A codec no other test uses: tests run in parallel and would share its tables.
    let unique = || {
        let mut i = info();
        i.codec.codebooks.sigma_p[0] = [0.125, 0.05, 0.01];
        i
    };
    let a = ClientSession::new(unique());
    let b = ClientSession::new(unique());
    assert!(Arc::ptr_eq(&a.decoder, &b.decoder));
    assert!(matches!(&a.codec, NodeCodec::Statistical(d) if Arc::ptr_eq(d, &a.decoder)));
    let mut other = info();
    other.codec.codebooks.sigma_p[0] = [0.2, 0.05, 0.01];
    let c = ClientSession::new(other);
    assert!(!Arc::ptr_eq(&a.decoder, &c.decoder));
    // The shared tables decode exactly what a session's own would.
    let own = SpDecoder::new(&unique().codec);
    let rec = record(0.25);
    assert_eq!(a.decoder.decode(&rec).ok(), own.decode(&rec).ok());
    // Once every session of a model is gone its tables go too; a new session builds its own.
    let weak = Arc::downgrade(&a.decoder);
    drop((a, b));
    assert!(weak.upgrade().is_none());
    let d = ClientSession::new(unique());
    assert_eq!(d.decoder.decode(&rec).ok(), own.decode(&rec).ok());
}

#[test]
fn shadows_of_the_current_light_are_taken_and_the_rest_refused_or_ignored() {
    use cas_protocol::msg::{LightRequest, LightSource, ShadowKind, ShadowUpdate};
    let mut s = started();
    let light = LightRequest {
        source: LightSource::Directional {
            toward: [0.0, 0.0, 1.0],
            angular_radius_rad: 0.0,
        },
        shadows: ShadowKind::Hard,
    };
    let ClientMsg::SetLight { seq, light: sent } = s.set_light(Some(light)) else {
        panic!("SetLight expected");
    };
    assert_eq!(sent, Some(light));
    let shadows = |light_seq, nodes: &[u64], visibility: Vec<u8>, complete| ShadowUpdate {
        light_seq,
        nodes: nodes.iter().map(|&n| NodeId(n)).collect(),
        visibility,
        complete,
    };
    // An older light's values are dropped.
    assert_eq!(
        s.apply_shadows(&shadows(seq - 1, &[3], vec![0], true)),
        Ok(0)
    );
    assert_eq!(s.visibility(NodeId(3)), None);
    // Coarse values first, then the rest: complete only once the whole cut has one.
    assert_eq!(
        s.apply_shadows(&shadows(seq, &[3, 4], vec![0, 255], true)),
        Ok(2)
    );
    assert!(!s.shadows_complete(), "node 5 has no value yet");
    assert_eq!(s.apply_shadows(&shadows(seq, &[5], vec![128], true)), Ok(1));
    assert!(s.shadows_complete());
    assert_eq!(s.visibility(NodeId(3)), Some(0.0));
    assert_eq!(s.visibility(NodeId(4)), Some(1.0));
    // Malformed or for nodes not held: refused, nothing applied.
    assert!(
        s.apply_shadows(&shadows(seq, &[4, 3], vec![9, 9], true))
            .is_err()
    );
    assert!(matches!(
        s.apply_shadows(&shadows(seq, &[3, 999], vec![9, 9], true)),
        Err(ShadowApplyError::NotHeld(NodeId(999)))
    ));
    assert!(s.apply_shadows(&shadows(seq, &[3], vec![], true)).is_err());
    assert_eq!(s.visibility(NodeId(3)), Some(0.0));
    // The same light again (after a Resume) keeps the values until new ones come.
    let again = s.light_request().expect("a light is set");
    assert!(matches!(again, ClientMsg::SetLight { seq: s2, .. } if s2 == seq + 1));
    assert_eq!(s.visibility(NodeId(3)), Some(0.0));
    assert!(!s.shadows_complete());
    // Off drops them.
    let _ = s.set_light(None);
    assert_eq!(s.visibility(NodeId(3)), None);
    assert!(!s.shadows_complete());
}

/// A split of `n` whose children named in `elide` travel without records.
fn split_eliding(n: u64, left: bool, right: bool) -> DeltaOp {
    let mut children = Vec::new();
    if !left {
        children.extend(record(-0.5));
    }
    if !right {
        children.extend(record(0.5));
    }
    DeltaOp::Split {
        node: NodeId(n),
        children,
        elided: cas_protocol::msg::Elided { left, right },
    }
}

#[test]
fn elided_records_are_held_hollow_and_filled_by_merges() {
    let mut s = ClientSession::new(info());
    let first = vec![
        DeltaOp::Root { record: None },
        split_eliding(1, true, false),
        split(2),
    ];
    let stats = s.apply(&update(0, first, &[4, 5, 3])).unwrap();
    assert_eq!(stats.payload_bytes, 3 * 13, "only the cut's records travel");
    assert_eq!(s.held_len(), 5);
    assert_eq!(s.hollow_len(), 2, "the root and node 2");
    assert!(s.record(NodeId(2)).is_none() && s.record(NodeId(3)).is_some());
    let Some(ClientMsg::Resume { hollow, .. }) = s.resume_request() else {
        panic!("no resume")
    };
    assert_eq!(hollow, vec![NodeId(1), NodeId(2)]);
    // A merge into hollow 2 carries its record; one into held 2 may not.
    let fill = DeltaOp::Merge {
        node: NodeId(2),
        record: Some(record(0.0)),
    };
    let mut again = ClientSession::new(info());
    again
        .apply(&update(
            0,
            vec![
                DeltaOp::Root {
                    record: Some(record(0.0)),
                },
                split(1),
                split(2),
            ],
            &[4, 5, 3],
        ))
        .unwrap();
    assert!(matches!(
        again.apply(&update(1, vec![fill.clone()], &[2, 3])),
        Err(SessionError::AlreadyHeld { .. })
    ));
    s.apply(&update(1, vec![fill], &[2, 3])).unwrap();
    assert_eq!((s.hollow_len(), s.record(NodeId(2)).is_some()), (1, true));
    // Merges into hollow 2, then into hollow 1 without its record: 1 would stay in the cut
    // without one, so the Update is refused and the session starts over.
    let mut s = ClientSession::new(info());
    s.apply(&update(
        0,
        vec![
            DeltaOp::Root { record: None },
            split_eliding(1, true, false),
            split(2),
        ],
        &[4, 5, 3],
    ))
    .unwrap();
    let folded = vec![DeltaOp::merge(NodeId(2)), DeltaOp::merge(NodeId(1))];
    assert!(matches!(
        s.apply(&update(1, folded, &[1])),
        Err(SessionError::RecordlessInCut { nodes: 1, .. })
    ));
    assert_eq!((s.cut_len(), s.resume_request()), (0, None));
    // With the root's record the same fold is fine.
    let mut s = ClientSession::new(info());
    s.apply(&update(
        0,
        vec![
            DeltaOp::Root { record: None },
            split_eliding(1, true, false),
            split(2),
        ],
        &[4, 5, 3],
    ))
    .unwrap();
    let folded = vec![
        DeltaOp::merge(NodeId(2)),
        DeltaOp::Merge {
            node: NodeId(1),
            record: Some(record(0.0)),
        },
    ];
    s.apply(&update(1, folded, &[1])).unwrap();
    assert_eq!((s.held_len(), s.hollow_len()), (1, 0));
}

#[test]
fn an_elided_record_never_split_is_refused() {
    let mut s = ClientSession::new(info());
    let bad = vec![
        DeltaOp::Root { record: None },
        split_eliding(1, false, true),
    ];
    assert!(matches!(
        s.apply(&update(0, bad, &[2, 3])),
        Err(SessionError::RecordlessInCut { nodes: 1, .. })
    ));
    assert_eq!(s.resume_request(), None, "no drawable cut is kept");
    // A split whose payload does not match its elisions.
    let mut s = started();
    let short = DeltaOp::Split {
        node: NodeId(3),
        children: pair(),
        elided: cas_protocol::msg::Elided {
            left: true,
            right: false,
        },
    };
    assert!(matches!(
        s.apply(&update(1, vec![short], &[4, 5, 6, 7])),
        Err(SessionError::WrongRecordLength { .. })
    ));
}
