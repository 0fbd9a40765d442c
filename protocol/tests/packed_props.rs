//! Properties of the packed Update: any Update of the server's shape (merges, then splits, of
//! distinct ids, records of the model's layout, the records of nodes split again elided or
//! not, merges with and without records) round-trips to its canonical order, and no byte
//! string makes the decoder panic.

use cas_protocol::NodeId;
use cas_protocol::msg::packed::{pack_update, unpack_update};
use cas_protocol::msg::{DeltaOp, Elided, RecordLayout, Update, canonical_order};
use proptest::prelude::*;

fn layouts() -> impl Strategy<Value = (RecordLayout, usize)> {
    prop_oneof![
        Just((
            RecordLayout::Statistical {
                position_bits: [11, 11, 10],
                color: false
            },
            13
        )),
        Just((
            RecordLayout::Statistical {
                position_bits: [10, 11, 11],
                color: true
            },
            17
        )),
        Just((RecordLayout::Opaque, 15)),
    ]
}

fn updates() -> impl Strategy<Value = (Update, RecordLayout)> {
    (
        layouts(),
        proptest::collection::btree_set(1u64..1 << 40, 0..40),
        // Small ids too, so that splits of a node and of its children meet.
        proptest::collection::btree_set(prop_oneof![1u64..64, 1u64..1 << 40], 0..40),
        any::<u64>(),
        any::<bool>(),
        any::<u64>(),
        any::<bool>(),
    )
        .prop_map(
            |((layout, len), merges, splits, digest, root, seed, elide)| {
                let mut state = seed;
                let mut bytes = |n: usize| -> Vec<u8> {
                    (0..n)
                        .map(|_| {
                            state = cas_protocol::msg::splitmix64(state);
                            state as u8
                        })
                        .collect()
                };
                let split_again = |id: u64| elide && splits.contains(&id);
                let mut ops = Vec::new();
                if root {
                    let record = (!split_again(1)).then(|| bytes(len));
                    ops.push(DeltaOp::Root { record });
                }
                for id in merges {
                    let record = (seed.rotate_left(id as u32) & 1 == 1).then(|| bytes(len));
                    ops.push(DeltaOp::Merge {
                        node: NodeId(id),
                        record,
                    });
                }
                for &id in splits.iter().rev() {
                    let elided = Elided {
                        left: split_again(2 * id),
                        right: split_again(2 * id + 1),
                    };
                    ops.push(DeltaOp::Split {
                        node: NodeId(id),
                        children: bytes(elided.records_sent() * len),
                        elided,
                    });
                }
                let update = Update {
                    seq: digest >> 3,
                    view_seq: digest as u32,
                    ops,
                    cut_len: (digest >> 32) as u32,
                    cut_digest: digest,
                    converged: digest & 1 == 1,
                };
                (update, layout)
            },
        )
}

proptest! {
    #[test]
    fn server_shaped_updates_round_trip((update, layout) in updates()) {
        let packed = pack_update(&update, layout).expect("server-shaped updates pack");
        prop_assert_eq!(unpack_update(&packed).expect("unpacks"), canonical_order(&update));
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = unpack_update(&bytes);
        // And as a stored body behind a valid header.
        let mut stored = vec![2u8, 0];
        stored.extend_from_slice(&bytes);
        let _ = unpack_update(&stored);
    }
}
