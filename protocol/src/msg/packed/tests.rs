use super::*;
use crate::msg::server::{DeltaOp, Elided};
use crate::msg::splitmix64;
use crate::node_id::NodeId;

fn noise(state: &mut u64, len: usize) -> Vec<u8> {
    (0..len)
        .map(|_| {
            *state = splitmix64(*state);
            *state as u8
        })
        .collect()
}

const SP: RecordLayout = RecordLayout::Statistical {
    position_bits: [11, 11, 10],
    color: false,
};

/// A first update: the root, then every node of the top levels split breadth-first, with
/// every record travelling.
fn first_update(record_len: usize, levels: u32) -> Update {
    first_update_eliding(record_len, levels, false)
}

/// The same, with the records of the nodes split again elided when `elide`.
fn first_update_eliding(record_len: usize, levels: u32, elide: bool) -> Update {
    let mut state = 1u64;
    let split_again = |id: u64| elide && id < (1u64 << levels);
    let mut ops = vec![DeltaOp::Root {
        record: (!split_again(1)).then(|| noise(&mut state, record_len)),
    }];
    for id in 1..(1u64 << levels) {
        let elided = Elided {
            left: split_again(2 * id),
            right: split_again(2 * id + 1),
        };
        ops.push(DeltaOp::Split {
            node: NodeId(id),
            children: noise(&mut state, elided.records_sent() * record_len),
            elided,
        });
    }
    Update {
        seq: 0,
        view_seq: 0,
        ops,
        cut_len: 1 << levels,
        cut_digest: 0x0123_4567_89ab_cdef,
        converged: true,
    }
}

fn canonical(update: &Update) -> Update {
    canonical_order(update)
}

#[test]
fn statistical_and_opaque_updates_round_trip() {
    for (layout, len) in [
        (SP, 13),
        (
            RecordLayout::Statistical {
                position_bits: [10, 11, 11],
                color: true,
            },
            17,
        ),
        (RecordLayout::Opaque, 15),
    ] {
        for elide in [false, true] {
            let update = first_update_eliding(len, 7, elide);
            let packed = pack_update(&update, layout).expect("packs");
            assert_eq!(unpack_update(&packed).expect("unpacks"), canonical(&update));
        }
    }
}

#[test]
fn elided_records_cost_nothing_and_wrong_elisions_are_not_packed() {
    let full = first_update_eliding(13, 6, false);
    let elided = first_update_eliding(13, 6, true);
    assert_eq!(
        elided.payload_bytes(),
        13 * 64,
        "only the 64 cut nodes travel"
    );
    let (a, b) = (
        pack_update(&full, SP).expect("packs"),
        pack_update(&elided, SP).expect("packs"),
    );
    assert!(
        b.len() * 3 < a.len() * 2,
        "{} of {} bytes",
        b.len(),
        a.len()
    );
    // An elision the split list does not imply, and a record sent that it would elide.
    let mut wrong = elided.clone();
    if let Some(DeltaOp::Split { elided, .. }) = wrong.ops.last_mut() {
        elided.left = true;
    }
    assert_eq!(pack_update(&wrong, SP), None, "elided leaf");
    let mut wrong = elided.clone();
    wrong.ops[0] = DeltaOp::Root {
        record: Some(vec![0; 13]),
    };
    assert_eq!(pack_update(&wrong, SP), None, "root sent though split");
}

#[test]
fn later_update_with_merges_and_unsorted_splits_round_trips() {
    let mut state = 9u64;
    let update = Update {
        seq: 12,
        view_seq: 40_000,
        ops: vec![
            DeltaOp::merge(NodeId(40)),
            DeltaOp::Merge {
                node: NodeId(20),
                record: Some(noise(&mut state, 13)),
            },
            DeltaOp::merge(NodeId(77)),
            DeltaOp::Merge {
                node: NodeId(9),
                record: Some(noise(&mut state, 13)),
            },
            DeltaOp::split(NodeId(300), noise(&mut state, 26)),
            DeltaOp::Split {
                node: NodeId(5),
                children: noise(&mut state, 13),
                elided: Elided {
                    left: false,
                    right: true,
                },
            },
            DeltaOp::split(NodeId(11), noise(&mut state, 26)),
            DeltaOp::split(NodeId(1 << 40), noise(&mut state, 26)),
        ],
        cut_len: 1234,
        cut_digest: u64::MAX,
        converged: false,
    };
    let packed = pack_update(&update, SP).expect("packs");
    let back = unpack_update(&packed).expect("unpacks");
    assert_eq!(back, canonical(&update));
    assert!(matches!(
        back.ops[0],
        DeltaOp::Merge {
            node: NodeId(77),
            record: None
        }
    ));
}

#[test]
fn updates_that_cannot_be_reordered_are_not_packed() {
    let split = DeltaOp::split(NodeId(2), vec![0; 26]);
    let mut u = first_update(13, 2);
    u.ops.push(DeltaOp::merge(NodeId(1)));
    assert_eq!(pack_update(&u, SP), None, "merge after split");
    let mut u = first_update(13, 2);
    u.ops.push(split.clone());
    assert_eq!(pack_update(&u, SP), None, "split named twice");
    let mut u = first_update(13, 2);
    u.ops.push(DeltaOp::Root {
        record: Some(vec![0; 13]),
    });
    assert_eq!(pack_update(&u, SP), None, "second root");
    let mut u = first_update(13, 2);
    u.ops.push(DeltaOp::split(NodeId(9), vec![0; 25]));
    assert_eq!(pack_update(&u, SP), None, "record length off the layout");
}

#[test]
fn coherent_records_shrink() {
    // Children near their parents, as a real tree has them: the packed form must beat the
    // plain record bytes by a wide margin.
    let f = fields::FieldLayout::statistical([11, 11, 10], false).expect("layout");
    let mut state = 3u64;
    let mut values = std::collections::HashMap::new();
    let root: fields::Fields = {
        let mut v = [0u32; fields::MAX_FIELDS];
        v[..3].copy_from_slice(&[1024, 1024, 512]);
        v
    };
    values.insert(1u64, root);
    let mut ops = Vec::new();
    let mut rec = Vec::new();
    f.join(&root, &mut rec);
    ops.push(DeltaOp::Root { record: Some(rec) });
    for id in 1u64..2048 {
        let parent = values[&id];
        let step = 512 >> (63 - id.leading_zeros()).min(9);
        let mut children = Vec::new();
        for (k, sign) in [(0u64, 1i64), (1, -1)] {
            let mut c = parent;
            for axis in 0..3 {
                state = splitmix64(state);
                let jitter = (state % 3) as i64 - 1;
                let v = i64::from(parent[axis]) + sign * i64::from(step) / 2 + jitter;
                c[axis] = v.clamp(0, (1 << f.width(axis)) - 1) as u32;
            }
            f.join(&c, &mut children);
            values.insert(2 * id + k, c);
        }
        ops.push(DeltaOp::split(NodeId(id), children));
    }
    let update = Update {
        seq: 0,
        view_seq: 0,
        ops,
        cut_len: 2048,
        cut_digest: 1,
        converged: true,
    };
    let packed = pack_update(&update, SP).expect("packs");
    assert!(
        packed.len() * 4 < update.payload_bytes(),
        "{} packed bytes for {} record bytes",
        packed.len(),
        update.payload_bytes()
    );
    assert_eq!(unpack_update(&packed).expect("unpacks"), canonical(&update));
}

#[test]
fn malformed_packed_updates_are_errors() {
    let packed = pack_update(&first_update(13, 6), SP).expect("packs");
    assert_eq!(unpack_update(&[]), Err(PackError::Truncated));
    assert_eq!(unpack_update(&[9, 0]), Err(PackError::UnknownFormat(9)));
    assert_eq!(unpack_update(&[2, 7, 0]), Err(PackError::UnknownMethod(7)));
    assert!(matches!(
        unpack_update(&[2, 1, 0xff, 0xff]),
        Err(PackError::Inflate(_))
    ));
    for cut in 0..packed.len() {
        assert!(unpack_update(&packed[..cut]).is_err(), "prefix {cut}");
    }
    // A stored body with trailing bytes, and one with a zero split gap.
    let mut body = body::encode(&first_update(13, 3), SP).expect("body");
    body.push(0);
    let mut stored = vec![2, 0];
    stored.extend_from_slice(&body);
    assert_eq!(
        unpack_update(&stored),
        Err(PackError::TrailingBytes { extra: 1 })
    );
    // A deflate bomb: far more than a frame once inflated.
    let bomb =
        miniz_oxide::deflate::compress_to_vec(&vec![0u8; crate::frame::MAX_FRAME_BYTES + 1024], 6);
    let mut packed_bomb = vec![2, 1];
    packed_bomb.extend_from_slice(&bomb);
    assert!(matches!(
        unpack_update(&packed_bomb),
        Err(PackError::Inflate(_))
    ));
    // Noise never panics.
    let mut state = 5u64;
    for len in 0..400 {
        let mut bytes = noise(&mut state, len);
        if let Some(b) = bytes.first_mut() {
            *b = 2;
        }
        if let Some(b) = bytes.get_mut(1) {
            *b %= 2;
        }
        let _ = unpack_update(&bytes);
    }
    // Mutations of a real packed update never panic.
    for i in 0..2000u64 {
        let mut bytes = packed.clone();
        let at = (splitmix64(i) as usize) % bytes.len();
        bytes[at] ^= 1 << (i % 8);
        let _ = unpack_update(&bytes);
    }
}
