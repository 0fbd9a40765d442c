//! Properties of the packed Update: any Update of the server's shape (merges, then splits, of
//! distinct ids, records of the model's layout) round-trips to its canonical order, and no
//! byte string makes the decoder panic.

use cas_protocol::NodeId;
use cas_protocol::msg::packed::{pack_update, unpack_update};
use cas_protocol::msg::{DeltaOp, RecordLayout, Update, canonical_order};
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
        proptest::collection::btree_set(1u64..1 << 40, 0..40),
        any::<u64>(),
        any::<bool>(),
        any::<u64>(),
    )
        .prop_map(|((layout, len), merges, splits, digest, root, seed)| {
            let mut state = seed;
            let mut bytes = |n: usize| -> Vec<u8> {
                (0..n)
                    .map(|_| {
                        state = cas_protocol::msg::splitmix64(state);
                        state as u8
                    })
                    .collect()
            };
            let mut ops = Vec::new();
            if root {
                ops.push(DeltaOp::Root { record: bytes(len) });
            }
            ops.extend(
                merges
                    .into_iter()
                    .map(|id| DeltaOp::Merge { node: NodeId(id) }),
            );
            ops.extend(splits.into_iter().rev().map(|id| DeltaOp::Split {
                node: NodeId(id),
                children: bytes(2 * len),
            }));
            let update = Update {
                seq: digest >> 3,
                view_seq: digest as u32,
                ops,
                cut_len: (digest >> 32) as u32,
                cut_digest: digest,
                converged: digest & 1 == 1,
            };
            (update, layout)
        })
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
        let mut stored = vec![1u8, 0];
        stored.extend_from_slice(&bytes);
        let _ = unpack_update(&stored);
    }
}
