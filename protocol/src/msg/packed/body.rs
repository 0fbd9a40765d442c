//! The uncompressed packed body: header, sorted op ids, root record, then the split payloads
//! (statistical records by field residual, anything else as length-prefixed bytes).

use super::bytes::{Reader, put_varint};
use super::fields::{FieldLayout, Fields};
use super::{PackError, RecordLayout};
use crate::msg::server::{DeltaOp, Update};
use crate::node_id::NodeId;

const FLAG_CONVERGED: u8 = 1;
const FLAG_ROOT: u8 = 2;
const LAYOUT_OPAQUE: u8 = 0;
const LAYOUT_STATISTICAL: u8 = 1;

struct Ops<'a> {
    root: Option<&'a [u8]>,
    /// Descending.
    merges: Vec<u64>,
    /// Ascending by id.
    splits: Vec<(u64, &'a [u8])>,
}

/// The ops as sorted lists, if the Update has the shape that allows it.
fn sorted_ops(update: &Update) -> Option<Ops<'_>> {
    let mut ops = Ops {
        root: None,
        merges: Vec::new(),
        splits: Vec::new(),
    };
    for (i, op) in update.ops.iter().enumerate() {
        match op {
            DeltaOp::Root { record } if i == 0 => ops.root = Some(record),
            DeltaOp::Merge { node } if ops.splits.is_empty() && node.0 > 0 => {
                ops.merges.push(node.0)
            }
            DeltaOp::Split { node, children } if node.0 > 0 => ops.splits.push((node.0, children)),
            _ => return None,
        }
    }
    ops.merges.sort_unstable_by(|a, b| b.cmp(a));
    ops.splits.sort_unstable_by_key(|s| s.0);
    let merges_distinct = ops.merges.windows(2).all(|w| w[0] != w[1]);
    let splits_distinct = ops.splits.windows(2).all(|w| w[0].0 != w[1].0);
    (merges_distinct && splits_distinct).then_some(ops)
}

pub(super) fn encode(update: &Update, layout: RecordLayout) -> Option<Vec<u8>> {
    let ops = sorted_ops(update)?;
    let mut out = Vec::with_capacity(64 + update.payload_bytes());
    put_varint(&mut out, update.seq);
    put_varint(&mut out, u64::from(update.view_seq));
    put_varint(&mut out, u64::from(update.cut_len));
    out.extend_from_slice(&update.cut_digest.to_le_bytes());
    let flags = if update.converged { FLAG_CONVERGED } else { 0 }
        | if ops.root.is_some() { FLAG_ROOT } else { 0 };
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
    for (i, &id) in ops.merges.iter().enumerate() {
        put_varint(&mut out, if i == 0 { id } else { prev - id });
        prev = id;
    }
    put_varint(&mut out, ops.splits.len() as u64);
    let mut prev = 0u64;
    for &(id, _) in &ops.splits {
        put_varint(&mut out, id - prev);
        prev = id;
    }
    match &fields {
        None => {
            if let Some(root) = ops.root {
                put_varint(&mut out, root.len() as u64);
                out.extend_from_slice(root);
            }
            for (_, payload) in &ops.splits {
                put_varint(&mut out, payload.len() as u64);
            }
            for (_, payload) in &ops.splits {
                out.extend_from_slice(payload);
            }
        }
        Some(f) => encode_records(f, &ops, &mut out)?,
    }
    Some(out)
}

fn encode_records(f: &FieldLayout, ops: &Ops, out: &mut Vec<u8>) -> Option<()> {
    let len = f.record_len();
    let mut known = Created::with_capacity(2 * ops.splits.len() + 1);
    if let Some(root) = ops.root {
        if root.len() != len {
            return None;
        }
        out.extend_from_slice(root);
        known.push(NodeId::ROOT.0, f.split(root));
    }
    let mut codes: Vec<Vec<u32>> = vec![Vec::with_capacity(2 * ops.splits.len()); f.len()];
    let mut previous_first = [0u32; super::fields::MAX_FIELDS];
    for &(id, payload) in &ops.splits {
        if payload.len() != 2 * len {
            return None;
        }
        let (a, b) = (f.split(&payload[..len]), f.split(&payload[len..]));
        let parent = known.find(id);
        let pred_a = FieldLayout::predict_first(parent.as_ref(), &previous_first);
        let pred_b = f.predict_second(parent.as_ref(), &a);
        for (field, stream) in codes.iter_mut().enumerate() {
            let pa = FieldLayout::refine_prediction(field, &a, pred_a[field]);
            let pb = FieldLayout::refine_prediction(field, &b, pred_b[field]);
            stream.push(f.residual(field, a[field], pa));
            stream.push(f.residual(field, b[field], pb));
        }
        previous_first = a;
        if let Some(left) = id.checked_mul(2) {
            known.push(left, a);
            known.push(left | 1, b);
        }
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
    if flags & !(FLAG_CONVERGED | FLAG_ROOT) != 0 {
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
    let mut ops = Vec::new();
    let merge_count = r.count(1, usize::MAX)?;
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
        ops.push(DeltaOp::Merge { node: NodeId(id) });
        prev = id;
    }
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
    let mut root_op = None;
    let payloads = match &fields {
        None => {
            if flags & FLAG_ROOT != 0 {
                let len = r.count(1, usize::MAX)?;
                root_op = Some(r.take(len)?.to_vec());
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
        Some(f) => decode_records(f, &mut r, flags & FLAG_ROOT != 0, &split_ids, &mut root_op)?,
    };
    r.finish()?;
    let mut all = Vec::with_capacity(1 + ops.len() + split_count);
    if let Some(record) = root_op {
        all.push(DeltaOp::Root { record });
    }
    all.append(&mut ops);
    all.extend(
        split_ids
            .into_iter()
            .zip(payloads)
            .map(|(id, children)| DeltaOp::Split {
                node: NodeId(id),
                children,
            }),
    );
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
    has_root: bool,
    split_ids: &[u64],
    root_op: &mut Option<Vec<u8>>,
) -> Result<Vec<Vec<u8>>, PackError> {
    let len = f.record_len();
    let mut known = Created::with_capacity(0);
    if has_root {
        let root = r.take(len)?;
        known.push(NodeId::ROOT.0, f.split(root));
        *root_op = Some(root.to_vec());
    }
    let records = 2 * split_ids.len();
    let plane_bytes: usize = (0..f.len()).map(|field| f.residual_bytes(field)).sum();
    if r.remaining() / plane_bytes.max(1) < records {
        return Err(PackError::Truncated);
    }
    known.entries.reserve(records);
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
    let mut previous_first = [0u32; super::fields::MAX_FIELDS];
    let mut payloads = Vec::with_capacity(split_ids.len());
    for (i, &id) in split_ids.iter().enumerate() {
        let parent = known.find(id);
        let pred_a = FieldLayout::predict_first(parent.as_ref(), &previous_first);
        let mut a = [0u32; super::fields::MAX_FIELDS];
        for field in 0..f.len() {
            let p = FieldLayout::refine_prediction(field, &a, pred_a[field]);
            a[field] = f.apply(field, codes[field][2 * i], p);
        }
        let pred_b = f.predict_second(parent.as_ref(), &a);
        let mut b = [0u32; super::fields::MAX_FIELDS];
        for field in 0..f.len() {
            let p = FieldLayout::refine_prediction(field, &b, pred_b[field]);
            b[field] = f.apply(field, codes[field][2 * i + 1], p);
        }
        let mut payload = Vec::with_capacity(2 * len);
        f.join(&a, &mut payload);
        f.join(&b, &mut payload);
        payloads.push(payload);
        previous_first = a;
        if let Some(left) = id.checked_mul(2) {
            known.push(left, a);
            known.push(left | 1, b);
        }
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
