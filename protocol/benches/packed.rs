//! Packing and unpacking Updates (protocol 3): field split, residuals, deflate, and back.
//!
//! Two shapes, both 17-byte records (with colour): a first view that refines from the root to
//! a cut of 32,768 nodes (every parent travels in the same Update, as a session's first
//! Update of lion-takanawa does), and a coherent step of 150 merges and 150 splits scattered
//! over the tree (parents already held: the second-child and previous-split predictions
//! only). Children differ from their parent by small steps, so deflate sees the runs it sees
//! on real records. Criterion reports records/s ("elements").
//!
//! Run: `cargo bench -p cas-protocol --bench packed`

use std::hint::black_box;

use cas_protocol::NodeId;
use cas_protocol::msg::packed::{pack_update, unpack_update};
use cas_protocol::msg::{DeltaOp, RecordLayout, Update, splitmix64};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

const RECORD_BYTES: usize = 17;
const LAYOUT: RecordLayout = RecordLayout::Statistical {
    position_bits: [11, 10, 11],
    color: true,
};

/// A record near `parent`: each byte moved by a small step, seeded by `seed`.
fn child_of(parent: &[u8], seed: u64) -> Vec<u8> {
    let r = splitmix64(seed);
    parent
        .iter()
        .enumerate()
        .map(|(i, &b)| b.wrapping_add(((r >> (3 * i % 60)) & 3) as u8))
        .collect()
}

fn first_view(leaves: u64) -> (Update, usize) {
    let root: Vec<u8> = (0..RECORD_BYTES as u8)
        .map(|i| i.wrapping_mul(37))
        .collect();
    let mut records = vec![Vec::new(), root.clone()];
    let mut ops = vec![DeltaOp::Root { record: Some(root) }];
    for id in 1..leaves {
        let parent = records[id as usize].clone();
        let a = child_of(&parent, 2 * id);
        let b = child_of(&parent, 2 * id + 1);
        ops.push(DeltaOp::split(NodeId(id), [a.clone(), b.clone()].concat()));
        records.push(a);
        records.push(b);
    }
    let count = 2 * (leaves as usize - 1) + 1;
    (update(ops, leaves), count)
}

fn coherent_step() -> (Update, usize) {
    let mut ops = Vec::new();
    let mut merges: Vec<u64> = (0..150u64).map(|i| 40_000 + 97 * i).collect();
    merges.sort_unstable_by(|a, b| b.cmp(a));
    ops.extend(merges.into_iter().map(|id| DeltaOp::merge(NodeId(id))));
    for i in 0..150u64 {
        let id = 20_000 + 131 * i;
        let parent: Vec<u8> = (0..RECORD_BYTES as u64)
            .map(|k| (splitmix64(id + k) & 0xff) as u8)
            .collect();
        let children = [child_of(&parent, 2 * id), child_of(&parent, 2 * id + 1)].concat();
        ops.push(DeltaOp::split(NodeId(id), children));
    }
    (update(ops, 30_000), 300)
}

fn update(ops: Vec<DeltaOp>, cut_len: u64) -> Update {
    Update {
        seq: 1,
        view_seq: 1,
        ops,
        cut_len: cut_len as u32,
        cut_digest: 0x1234_5678,
        converged: true,
    }
}

fn bench(c: &mut Criterion) {
    for (name, (update, records)) in [
        ("first_view_32k", first_view(32_768)),
        ("coherent_step_300", coherent_step()),
    ] {
        let packed = pack_update(&update, LAYOUT).expect("packable");
        assert_eq!(
            cas_protocol::msg::canonical_order(&unpack_update(&packed).expect("unpacks")),
            cas_protocol::msg::canonical_order(&update)
        );
        let mut group = c.benchmark_group(format!("packed/{name}"));
        group.throughput(Throughput::Elements(records as u64));
        group.bench_function("pack", |b| {
            b.iter(|| pack_update(black_box(&update), LAYOUT))
        });
        group.bench_function("unpack", |b| b.iter(|| unpack_update(black_box(&packed))));
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
