//! The packed form of an [`Update`] (protocol 3, negotiated in Hello): the same ops and the
//! same 13/17-byte node records, laid out to be small and then deflated.
//!
//! * **Ops by sorted id.** Merges are applied deepest-first and splits parent-first, so an
//!   Update whose merges all come before its splits (what the server's pass produces) can be
//!   sent as two sorted id lists: merges descending, splits ascending, each as varint gaps.
//!   Applying them in that order gives the same cut and digest as the original order. An
//!   Update of any other shape is not packed ([`pack_update`] returns `None`) and travels
//!   plain.
//! * **Elision implied.** In an Update flagged as eliding, a child (or the root) travels
//!   without its record exactly when the Update splits it too, so the split list says which
//!   records are absent; an Update that elides some but not all such records is not packed.
//!   A bitmap after the merge ids says which Merges carry a record.
//! * **Records by field.** Statistical records are split into their bit fields and each field
//!   is coded as a residual against a prediction (`fields`), one byte plane per residual byte,
//!   so the deflate stage sees long runs of small numbers. Other records (differential point
//!   blocks) travel as they are, with their lengths.
//! * **Deflate** (RFC 1951, `miniz_oxide`, pure Rust for the browser) over the whole body,
//!   unless it would not shrink it.
//!
//! Unpacking refuses every malformed input with a [`PackError`]: truncation, counts beyond
//! what the bytes can hold, unsorted or repeated ids, a body that inflates past
//! [`crate::frame::MAX_FRAME_BYTES`].

mod body;
mod bytes;
mod fields;

use thiserror::Error;

use super::server::Update;

/// Version byte of the packed body.
const PACKED_FORMAT: u8 = 2;
const METHOD_STORED: u8 = 0;
const METHOD_DEFLATE: u8 = 1;
/// Deflate level: 6 (zlib's default) up to 1 MiB of body, 1 above, where the time to pack a
/// first view of a large model matters more than its last percent.
const LARGE_BODY_BYTES: usize = 1 << 20;

/// How the node records of a model are laid out, so the packer can code them by field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordLayout {
    /// Records are opaque byte strings (differential point blocks).
    Opaque,
    /// 13-byte statistical records (17 with colour); `position_bits` are the μ_p widths per
    /// axis (`crate::sp::position_bits`).
    Statistical { position_bits: [u8; 3], color: bool },
}

impl RecordLayout {
    /// The layout of a model's records.
    pub fn of(codec: &crate::quant::ModelCodec) -> Self {
        match codec.kind {
            crate::quant::ModelKind::Statistical => RecordLayout::Statistical {
                position_bits: crate::sp::position_code::position_bits(&codec.quant),
                color: codec.has_color,
            },
            crate::quant::ModelKind::Differential => RecordLayout::Opaque,
        }
    }
}

/// Why a packed Update cannot be unpacked.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum PackError {
    #[error("packed update ends early")]
    Truncated,
    #[error("packed update has {extra} bytes after its end")]
    TrailingBytes { extra: usize },
    #[error("packed update format {0} is not known (this build reads format 2)")]
    UnknownFormat(u8),
    #[error("packed update compression method {0} is not known")]
    UnknownMethod(u8),
    #[error("packed update does not inflate: {0}")]
    Inflate(String),
    #[error("a varint in the packed update is longer than 64 bits")]
    VarintOverflow,
    #[error("a count in the packed update exceeds what its bytes can hold")]
    CountTooLarge,
    #[error("node ids of the packed update are not strictly ordered or leave the id range")]
    BadIds,
    #[error("the packed update's record layout is impossible")]
    BadLayout,
    #[error("a value of the packed update does not fit its field")]
    FieldOverflow,
}

/// The packed bytes of `update`, or `None` when its ops cannot be sent as sorted lists (a
/// Merge after a Split, a Root after the first op, an id named twice) or its records do not
/// match `layout`.
pub fn pack_update(update: &Update, layout: RecordLayout) -> Option<Vec<u8>> {
    let body = body::encode(update, layout)?;
    let level = if body.len() > LARGE_BODY_BYTES { 1 } else { 6 };
    let deflated = miniz_oxide::deflate::compress_to_vec(&body, level);
    let mut out = Vec::with_capacity(2 + deflated.len().min(body.len()));
    out.push(PACKED_FORMAT);
    if deflated.len() < body.len() {
        out.push(METHOD_DEFLATE);
        out.extend_from_slice(&deflated);
    } else {
        out.push(METHOD_STORED);
        out.extend_from_slice(&body);
    }
    Some(out)
}

/// `update` with its ops in the order a packed Update delivers them: Root, merges by
/// descending id, splits by ascending id (what to compare a received Update with, since a
/// session sends each Update packed or plain, whichever is smaller).
pub fn canonical_order(update: &Update) -> Update {
    use super::server::DeltaOp;
    let mut u = update.clone();
    u.ops.sort_by_key(|op| match op {
        DeltaOp::Root { .. } => (0, 0i128),
        DeltaOp::Merge { node, .. } => (1, -i128::from(node.0)),
        DeltaOp::Split { node, .. } => (2, i128::from(node.0)),
    });
    u
}

/// The Update of a packed body; its ops come in the canonical order (Root, merges by
/// descending id, splits by ascending id).
pub fn unpack_update(packed: &[u8]) -> Result<Update, PackError> {
    let (&format, rest) = packed.split_first().ok_or(PackError::Truncated)?;
    if format != PACKED_FORMAT {
        return Err(PackError::UnknownFormat(format));
    }
    let (&method, data) = rest.split_first().ok_or(PackError::Truncated)?;
    match method {
        METHOD_STORED => body::decode(data),
        METHOD_DEFLATE => {
            let body = miniz_oxide::inflate::decompress_to_vec_with_limit(
                data,
                crate::frame::MAX_FRAME_BYTES,
            )
            .map_err(|e| PackError::Inflate(format!("{:?}", e.status)))?;
            body::decode(&body)
        }
        other => Err(PackError::UnknownMethod(other)),
    }
}

#[cfg(test)]
mod tests;
