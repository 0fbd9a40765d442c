//! The uncompressed packed body: header, sorted op ids, which merges carry a record, the root
//! and merge records, then the split payloads (statistical records by field residual, anything
//! else as length-prefixed bytes).
//!
//! Elided records (see [`DeltaOp`]) cost nothing here: in an Update flagged as eliding, a node
//! it creates is elided exactly when it splits it too, which both ends see from the split
//! list. An Update that elides some such records and not others, or any other record, is not
//! packed; one that elides none (a differential model's) is packed unflagged.

use super::bytes::{Reader, put_varint};
use super::fields::{FieldLayout, Fields, MAX_FIELDS};
use super::{PackError, RecordLayout};
use crate::msg::server::{DeltaOp, Elided, Update};
use crate::node_id::NodeId;

const FLAG_CONVERGED: u8 = 1;
const FLAG_ROOT: u8 = 2;
/// Every node this Update creates and splits again travels without its record.
const FLAG_ELIDES: u8 = 4;
const LAYOUT_OPAQUE: u8 = 0;
const LAYOUT_STATISTICAL: u8 = 1;

struct Ops<'a> {
    /// The Root op's record, `Some(None)` when it is elided.
    root: Option<Option<&'a [u8]>>,
    /// Descending, with the record a merge into a hollow node carries.
    merges: Vec<(u64, Option<&'a [u8]>)>,
    /// Ascending by id.
    splits: Vec<(u64, &'a [u8], Elided)>,
    /// The Update elides every record the split list allows (else none).
    elides: bool,
}

/// Whether `id` is split by this Update (`split_ids` ascending).
fn is_split(split_ids: &[u64], id: u64) -> bool {
    split_ids.binary_search(&id).is_ok()
}

/// Which children of split `id` carry no record: with `elides`, those the same Update splits.
fn implied_elision(split_ids: &[u64], id: u64, elides: bool) -> Elided {
    match id.checked_mul(2) {
        Some(left) if elides => Elided {
            left: is_split(split_ids, left),
            right: is_split(split_ids, left | 1),
        },
        _ => Elided::NONE,
    }
}

/// The ops as sorted lists, if the Update has the shape that allows it.
fn sorted_ops(update: &Update) -> Option<Ops<'_>> {
    let mut ops = Ops {
        root: None,
        merges: Vec::new(),
        splits: Vec::new(),
        elides: false,
    };
    for (i, op) in update.ops.iter().enumerate() {
        match op {
            DeltaOp::Root { record } if i == 0 => ops.root = Some(record.as_deref()),
            DeltaOp::Merge { node, record } if ops.splits.is_empty() && node.0 > 0 => {
                ops.merges.push((node.0, record.as_deref()))
            }
            DeltaOp::Split {
                node,
                children,
                elided,
            } if node.0 > 0 => ops.splits.push((node.0, children, *elided)),
            _ => return None,
        }
    }
    ops.merges.sort_unstable_by_key(|m| std::cmp::Reverse(m.0));
    ops.splits.sort_unstable_by_key(|s| s.0);
    let merges_distinct = ops.merges.windows(2).all(|w| w[0].0 != w[1].0);
    let splits_distinct = ops.splits.windows(2).all(|w| w[0].0 != w[1].0);
    if !(merges_distinct && splits_distinct) {
        return None;
    }
    let split_ids: Vec<u64> = ops.splits.iter().map(|s| s.0).collect();
    ops.elides =
        ops.root.is_some_and(|r| r.is_none()) || ops.splits.iter().any(|s| s.2 != Elided::NONE);
    let elision_implied = ops
        .splits
        .iter()
        .all(|&(id, _, elided)| elided == implied_elision(&split_ids, id, ops.elides));
    let root_implied = ops.root.is_none_or(|record| {
        record.is_none() == (ops.elides && is_split(&split_ids, NodeId::ROOT.0))
    });
    (elision_implied && root_implied).then_some(ops)
}

pub(super) fn encode(update: &Update, layout: RecordLayout) -> Option<Vec<u8>> {
    let ops = sorted_ops(update)?;
    let mut out = Vec::with_capacity(64 + update.payload_bytes());
    put_varint(&mut out, update.seq);
    put_varint(&mut out, u64::from(update.view_seq));
    put_varint(&mut out, u64::from(update.cut_len));
    out.extend_from_slice(&update.cut_digest.to_le_bytes());
    let flags = if update.converged { FLAG_CONVERGED } else { 0 }
        | if ops.root.is_some() { FLAG_ROOT } else { 0 }
        | if ops.elides { FLAG_ELIDES } else { 0 };
    out.push(flags);
    let fields = match layout {
        RecordLayout::Opaque => {
            out.push(LAYOUT_OPAQUE);
            None
        }
        RecordLayout::Statistical {
            position_bits,
            color,
        } => {
            out.push(LAYOUT_STATISTICAL);
            out.extend_from_slice(&position_bits);
            out.push(u8::from(color));
            Some(FieldLayout::statistical(position_bits, color).ok()?)
        }
    };
    put_varint(&mut out, ops.merges.len() as u64);
    let mut prev = 0u64;
    for (i, &(id, _)) in ops.merges.iter().enumerate() {
        put_varint(&mut out, if i == 0 { id } else { prev - id });
        prev = id;
    }
    let mut with_record = vec![0u8; ops.merges.len().div_ceil(8)];
    for (i, (_, record)) in ops.merges.iter().enumerate() {
        if record.is_some() {
            with_record[i / 8] |= 1 << (i % 8);
        }
    }
    out.extend_from_slice(&with_record);
    put_varint(&mut out, ops.splits.len() as u64);
    let mut prev = 0u64;
    for &(id, _, _) in &ops.splits {
        put_varint(&mut out, id - prev);
        prev = id;
    }
    // Root and merge records, whole.
    let lone = ops
        .root
        .into_iter()
        .flatten()
        .chain(ops.merges.iter().filter_map(|m| m.1));
    match &fields {
        None => {
            for record in lone {
                put_varint(&mut out, record.len() as u64);
                out.extend_from_slice(record);
            }
            for (_, payload, _) in &ops.splits {
                put_varint(&mut out, payload.len() as u64);
            }
            for (_, payload, _) in &ops.splits {
                out.extend_from_slice(payload);
            }
        }
        Some(f) => {
            for record in lone {
                if record.len() != f.record_len() {
                    return None;
                }
                out.extend_from_slice(record);
            }
            let root = ops.root.flatten().map(|r| f.split(r));
            encode_records(f, root, &ops.splits, &mut out)?;
        }
    }
    Some(out)
}

/// Predictions of the records one split sends: a first child from its parent (when the
/// parent's record travelled earlier in this Update) or the previous first child, a second
/// child from the parent and its sibling. A lone second child is predicted as a first.
struct Predictor {
    known: Created,
    previous_first: Fields,
}

impl Predictor {
    fn new(root: Option<Fields>, splits: usize) -> Self {
        let mut known = Created::with_capacity(2 * splits + 1);
        if let Some(root) = root {
            known.push(NodeId::ROOT.0, root);
        }
        Predictor {
            known,
            previous_first: [0u32; MAX_FIELDS],
        }
    }

    /// Codes (encoding) or values (decoding) of the sent children of split `id`, in order;
    /// `code` turns one record's fields, given their prediction, into what is stored and back.
    fn split<F>(
        &mut self,
        f: &FieldLayout,
        id: u64,
        elided: Elided,
        mut code: F,
    ) -> Result<(), PackError>
    where
        F: FnMut(&dyn Fn(usize, &Fields) -> u32) -> Result<Fields, PackError>,
    {
        let parent = self.known.find(id);
        let mut first = None;
        if !elided.left {
            let pred = FieldLayout::predict_first(parent.as_ref(), &self.previous_first);
            let a =
                code(&|field, so_far| FieldLayout::refine_prediction(field, so_far, pred[field]))?;
            self.previous_first = a;
            first = Some(a);
        }
        let mut second = None;
        if !elided.right {
            let pred = match &first {
                Some(a) => f.predict_second(parent.as_ref(), a),
                None => FieldLayout::predict_first(parent.as_ref(), &self.previous_first),
            };
            let b =
                code(&|field, so_far| FieldLayout::refine_prediction(field, so_far, pred[field]))?;
            second = Some(b);
        }
        if let Some(left) = id.checked_mul(2) {
            if let Some(a) = first {
                self.known.push(left, a);
            }
            if let Some(b) = second {
                self.known.push(left | 1, b);
            }
        }
        Ok(())
    }
}

fn encode_records(
    f: &FieldLayout,
    root: Option<Fields>,
    splits: &[(u64, &[u8], Elided)],
    out: &mut Vec<u8>,
) -> Option<()> {
    let len = f.record_len();
    let mut predictor = Predictor::new(root, splits.len());
    let mut codes: Vec<Vec<u32>> = vec![Vec::with_capacity(2 * splits.len()); f.len()];
    for &(id, payload, elided) in splits {
        if payload.len() != elided.records_sent() * len {
            return None;
        }
        let mut records = payload.chunks_exact(len).map(|r| f.split(r));
        predictor
            .split(f, id, elided, |predict| {
                let fields = records.next().ok_or(PackError::Truncated)?;
                for (field, stream) in codes.iter_mut().enumerate() {
                    stream.push(f.residual(field, fields[field], predict(field, &fields)));
                }
                Ok(fields)
            })
            .ok()?;
    }
    for (field, stream) in codes.iter().enumerate() {
        for byte in 0..f.residual_bytes(field) {
            out.extend(stream.iter().map(|c| (c >> (8 * byte)) as u8));
        }
    }
    Some(())
}

pub(super) fn decode(body: &[u8]) -> Result<Update, PackError> {
    let mut r = Reader::new(body);
    let seq = r.varint()?;
    let view_seq = u32::try_from(r.varint()?).map_err(|_| PackError::FieldOverflow)?;
    let cut_len = u32::try_from(r.varint()?).map_err(|_| PackError::FieldOverflow)?;
    let cut_digest = r.u64_le()?;
    let flags = r.byte()?;
    if flags & !(FLAG_CONVERGED | FLAG_ROOT | FLAG_ELIDES) != 0 {
        return Err(PackError::BadLayout);
    }
    let fields = match r.byte()? {
        LAYOUT_OPAQUE => None,
        LAYOUT_STATISTICAL => {
            let bits = [r.byte()?, r.byte()?, r.byte()?];
            let color = match r.byte()? {
                0 => false,
                1 => true,
                _ => return Err(PackError::BadLayout),
            };
            Some(FieldLayout::statistical(bits, color)?)
        }
        _ => return Err(PackError::BadLayout),
    };
    let merge_count = r.count(1, usize::MAX)?;
    let mut merge_ids = Vec::with_capacity(merge_count);
    let mut prev = 0u64;
    for i in 0..merge_count {
        let v = r.varint()?;
        let id = if i == 0 {
            v
        } else {
            prev.checked_sub(v).ok_or(PackError::BadIds)?
        };
        if id == 0 || (i > 0 && v == 0) {
            return Err(PackError::BadIds);
        }
        merge_ids.push(id);
        prev = id;
    }
    let with_record = r.take(merge_count.div_ceil(8))?;
    let merge_has_record = |i: usize| with_record[i / 8] & (1 << (i % 8)) != 0;
    let split_count = r.count(1, usize::MAX)?;
    let mut split_ids = Vec::with_capacity(split_count);
    let mut prev = 0u64;
    for _ in 0..split_count {
        let gap = r.varint()?;
        let id = prev.checked_add(gap).ok_or(PackError::BadIds)?;
        if gap == 0 {
            return Err(PackError::BadIds);
        }
        split_ids.push(id);
        prev = id;
    }
    let has_root = flags & FLAG_ROOT != 0;
    let elides = flags & FLAG_ELIDES != 0;
    let root_sent = has_root && !(elides && is_split(&split_ids, NodeId::ROOT.0));
    let lone_count =
        usize::from(root_sent) + (0..merge_count).filter(|&i| merge_has_record(i)).count();
    let elisions: Vec<Elided> = split_ids
        .iter()
        .map(|&id| implied_elision(&split_ids, id, elides))
        .collect();
    let mut lone = Vec::with_capacity(lone_count);
    let payloads = match &fields {
        None => {
            for _ in 0..lone_count {
                let len = r.count(1, usize::MAX)?;
                lone.push(r.take(len)?.to_vec());
            }
            let mut lens = Vec::with_capacity(split_count);
            for _ in 0..split_count {
                lens.push(r.count(0, r.remaining())?);
            }
            let mut payloads = Vec::with_capacity(split_count);
            for len in lens {
                payloads.push(r.take(len)?.to_vec());
            }
            payloads
        }
        Some(f) => {
            for _ in 0..lone_count {
                lone.push(r.take(f.record_len())?.to_vec());
            }
            let root = if root_sent {
                lone.first().map(|r| f.split(r))
            } else {
                None
            };
            decode_records(f, &mut r, root, &split_ids, &elisions)?
        }
    };
    r.finish()?;
    let mut lone = lone.into_iter();
    let mut all = Vec::with_capacity(1 + merge_count + split_count);
    if has_root {
        let record = if root_sent { lone.next() } else { None };
        all.push(DeltaOp::Root { record });
    }
    for (i, id) in merge_ids.into_iter().enumerate() {
        let record = if merge_has_record(i) {
            lone.next()
        } else {
            None
        };
        all.push(DeltaOp::Merge {
            node: NodeId(id),
            record,
        });
    }
    all.extend(split_ids.into_iter().zip(payloads).zip(elisions).map(
        |((id, children), elided)| DeltaOp::Split {
            node: NodeId(id),
            children,
            elided,
        },
    ));
    Ok(Update {
        seq,
        view_seq,
        ops: all,
        cut_len,
        cut_digest,
        converged: flags & FLAG_CONVERGED != 0,
    })
}

fn decode_records(
    f: &FieldLayout,
    r: &mut Reader,
    root: Option<Fields>,
    split_ids: &[u64],
    elisions: &[Elided],
) -> Result<Vec<Vec<u8>>, PackError> {
    let len = f.record_len();
    let records: usize = elisions.iter().map(|e| e.records_sent()).sum();
    let plane_bytes: usize = (0..f.len()).map(|field| f.residual_bytes(field)).sum();
    if r.remaining() / plane_bytes.max(1) < records {
        return Err(PackError::Truncated);
    }
    let mut codes: Vec<Vec<u32>> = Vec::with_capacity(f.len());
    for field in 0..f.len() {
        let mut stream = vec![0u32; records];
        for byte in 0..f.residual_bytes(field) {
            for (code, &b) in stream.iter_mut().zip(r.take(records)?) {
                *code |= u32::from(b) << (8 * byte);
            }
        }
        codes.push(stream);
    }
    let mut predictor = Predictor::new(root, split_ids.len());
    let mut next = 0usize;
    let mut payloads = Vec::with_capacity(split_ids.len());
    for (&id, &elided) in split_ids.iter().zip(elisions) {
        let mut payload = Vec::with_capacity(elided.records_sent() * len);
        predictor.split(f, id, elided, |predict| {
            let mut v = [0u32; MAX_FIELDS];
            for field in 0..f.len() {
                let code = codes[field]
                    .get(next)
                    .copied()
                    .ok_or(PackError::Truncated)?;
                v[field] = f.apply(field, code, predict(field, &v));
            }
            next += 1;
            f.join(&v, &mut payload);
            Ok(v)
        })?;
        payloads.push(payload);
    }
    Ok(payloads)
}

/// The records created earlier in this Update, by id, so a split's children are predicted
/// from their parent when it travelled too. Splits come in strictly ascending id order and a
/// split of `p` creates `2p` then `2p + 1`, so the entries are pushed in ascending order and
/// looked up in ascending order: one forward cursor does what a map would, without hashing.
struct Created {
    entries: Vec<(u64, Fields)>,
    cursor: usize,
}

impl Created {
    fn with_capacity(n: usize) -> Self {
        Created {
            entries: Vec::with_capacity(n),
            cursor: 0,
        }
    }

    fn push(&mut self, id: u64, fields: Fields) {
        self.entries.push((id, fields));
    }

    /// The record of `id`, if it was created earlier; `id` must not be below the last one
    /// asked for (earlier entries are skipped for good).
    fn find(&mut self, id: u64) -> Option<Fields> {
        while let Some(&(at, fields)) = self.entries.get(self.cursor) {
            if at > id {
                return None;
            }
            if at == id {
                return Some(fields);
            }
            self.cursor += 1;
        }
        None
    }
}
