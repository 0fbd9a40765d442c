//! Packed Updates against plain ones over real archives (statistical bunny and lion with
//! colour, differential bunny): every Update of an approach/orbit/retreat, with and without a
//! byte budget and across a Resume, goes through both encodings and the decoder, and two
//! client sessions apply the results. Their cuts and digests must agree after every Update
//! (the packed ops come reordered, merges deepest first and splits parent first), the packed
//! records must be the plain ones bit for bit, and packing must make the stream smaller.

#![allow(clippy::unwrap_used)]

#[path = "stream/common.rs"]
mod common;

use std::collections::HashMap;
use std::sync::Arc;

use cas_client::session::ClientSession;
use cas_protocol::NodeId;
use cas_protocol::msg::{
    ClientMsg, DeltaOp, Elided, RecordLayout, ServerMsg, Update, ViewMode, decode_server,
    encode_server, encode_update_packed,
};
use cas_server::cut::{CutMirror, ServedModel};
use common::{BUNNY, BUNNY_DP, LION, Model, sequence, served, view};

fn through_wire(update: &Update, layout: RecordLayout) -> (Update, Update, usize, usize) {
    let plain_bytes = encode_server(&ServerMsg::Update(update.clone())).unwrap();
    let packed_bytes = encode_update_packed(update.clone(), layout).unwrap();
    let plain = match decode_server(&plain_bytes).unwrap() {
        ServerMsg::Update(u) => u,
        other => panic!("plain decoded to {other:?}"),
    };
    let packed = match decode_server(&packed_bytes).unwrap() {
        ServerMsg::Update(u) => u,
        other => panic!("packed decoded to {other:?}"),
    };
    (plain, packed, plain_bytes.len(), packed_bytes.len())
}

/// Records by node id: what each op brought (the same for both paths), with the children a
/// split elided.
fn records(update: &Update) -> HashMap<NodeId, (Vec<u8>, Option<Elided>)> {
    update
        .ops
        .iter()
        .filter_map(|op| match op {
            DeltaOp::Split {
                node,
                children,
                elided,
            } => Some((*node, (children.clone(), Some(*elided)))),
            DeltaOp::Root { record } => Some((NodeId::ROOT, (record.clone()?, None))),
            DeltaOp::Merge { node, record } => Some((*node, (record.clone()?, None))),
        })
        .collect()
}

fn compare(
    update: &Update,
    layout: RecordLayout,
    plain_session: &mut ClientSession,
    packed_session: &mut ClientSession,
    totals: &mut (usize, usize),
) {
    let (plain, packed, plain_len, packed_len) = through_wire(update, layout);
    assert_eq!(&plain, update, "plain encoding is exact");
    assert_eq!(
        records(&packed),
        records(update),
        "packed records are the plain ones"
    );
    assert_eq!(
        (
            packed.seq,
            packed.view_seq,
            packed.cut_len,
            packed.cut_digest,
            packed.converged
        ),
        (
            update.seq,
            update.view_seq,
            update.cut_len,
            update.cut_digest,
            update.converged
        )
    );
    plain_session.apply(&plain).unwrap();
    packed_session.apply(&packed).unwrap();
    assert_eq!(plain_session.cut_len(), packed_session.cut_len());
    assert_eq!(plain_session.digest(), packed_session.digest());
    totals.0 += plain_len;
    totals.1 += packed_len;
}

fn stream(model: &Model, served: &Arc<ServedModel>, budget: Option<u32>) -> (usize, usize) {
    let layout = RecordLayout::of(served.codec());
    let (mut mirror, first) = CutMirror::new(Arc::clone(served));
    let mut plain_session = ClientSession::new(served.info());
    let mut packed_session = ClientSession::new(served.info());
    let mut totals = (0, 0);
    compare(
        &first,
        layout,
        &mut plain_session,
        &mut packed_session,
        &mut totals,
    );
    let cameras = sequence(model, served, 10);
    let half = cameras.len() / 2;
    for (i, camera) in cameras.into_iter().enumerate() {
        if i == half {
            // Reconnect: both sessions resume with the cut they hold.
            let Some(ClientMsg::Resume { cut, hollow, .. }) = packed_session.resume_request()
            else {
                panic!("no cut to resume")
            };
            let (resumed, update) = CutMirror::resume(Arc::clone(served), &cut, &hollow).unwrap();
            mirror = resumed;
            compare(
                &update,
                layout,
                &mut plain_session,
                &mut packed_session,
                &mut totals,
            );
        }
        let v = view(i as u32 + 1, camera, ViewMode::ViewDependent, budget);
        let update = mirror.apply_view(&v).unwrap();
        compare(
            &update,
            layout,
            &mut plain_session,
            &mut packed_session,
            &mut totals,
        );
    }
    println!(
        "{} budget {budget:?}: plain {} B, packed {} B ({:.2})",
        model.name,
        totals.0,
        totals.1,
        totals.1 as f64 / totals.0 as f64
    );
    totals
}

fn check(model: &Model, at_most: f64) {
    let Some(served) = served(model) else { return };
    for budget in [None, Some(4096)] {
        let (plain, packed) = stream(model, &served, budget);
        assert!(
            (packed as f64) < at_most * plain as f64,
            "{}: packed {packed} B is not below {at_most} of plain {plain} B",
            model.name
        );
    }
}

#[test]
fn bunny_packed_equals_plain() {
    check(&BUNNY, 0.9);
}

#[test]
fn lion_packed_equals_plain() {
    check(&LION, 0.9);
}

#[test]
fn bunny_dp_packed_equals_plain() {
    check(&BUNNY_DP, 1.0);
}
