//! The LAS 1.4 header (375 bytes), the VLRs after it and the EVLR headers at the end: the
//! fields the reader and the stream model use, each checked before it is trusted (magic,
//! version 1.4, point format 6–8, scale, bounds, the VLR chain staying before the point data).
//! The COPC info VLR (user "copc", record 1, 160 bytes) may be found anywhere in the chain,
//! though the spec puts it first; the laszip VLR must be there too, since COPC chunks are LAZ.

use std::io::{Read, Seek};
use std::ops::Range;

use glam::DVec3;

use super::error::CopcError;
use super::read::{array_at, read_at};

/// Size of the LAS 1.4 header.
pub const LAS14_HEADER_BYTES: u16 = 375;
const VLR_HEADER_BYTES: u64 = 54;
const EVLR_HEADER_BYTES: u64 = 60;
const COPC_INFO_BYTES: u64 = 160;

/// The LAS header fields the reader and the stream model use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LasHeader {
    pub version_major: u8,
    pub version_minor: u8,
    pub header_size: u16,
    pub offset_to_point_data: u32,
    pub vlr_count: u32,
    /// Point data record format with the LAZ compression bits cleared (6, 7 or 8).
    pub point_format: u8,
    pub point_record_len: u16,
    pub point_count: u64,
    pub scale: DVec3,
    pub offset: DVec3,
    /// World bounds of the points.
    pub min: DVec3,
    pub max: DVec3,
    pub evlr_offset: u64,
    pub evlr_count: u32,
}

/// The COPC info VLR's payload.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CopcInfo {
    /// World centre of the octree's root cube.
    pub center: DVec3,
    /// Half the root cube's side.
    pub halfsize: f64,
    /// Point spacing at the root; halved at each level.
    pub spacing: f64,
    pub root_hier_offset: u64,
    pub root_hier_size: u64,
    pub gpstime_min: f64,
    pub gpstime_max: f64,
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes(array_at(b, at))
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(array_at(b, at))
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(array_at(b, at))
}
fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(array_at(b, at))
}
fn dvec3_at(b: &[u8], at: usize) -> DVec3 {
    DVec3::new(f64_at(b, at), f64_at(b, at + 8), f64_at(b, at + 16))
}

/// A VLR/EVLR user id: 16 bytes, NUL-padded.
fn user_id_is(raw: &[u8], want: &[u8]) -> bool {
    let end = raw.iter().position(|&b| b == 0).unwrap_or(raw.len());
    raw.get(..end) == Some(want)
}

/// Smallest record of the point formats COPC allows (6, 7, 8).
fn min_record_len(format: u8) -> Option<u16> {
    match format {
        6 => Some(30),
        7 => Some(36),
        8 => Some(38),
        _ => None,
    }
}

pub(crate) fn parse_header(b: &[u8], file_len: u64) -> Result<LasHeader, CopcError> {
    let magic: [u8; 4] = array_at(b, 0);
    if &magic != b"LASF" {
        return Err(CopcError::BadMagic(magic));
    }
    let (version_major, version_minor) = (b.get(24).copied(), b.get(25).copied());
    let (version_major, version_minor) = (version_major.unwrap_or(0), version_minor.unwrap_or(0));
    if (version_major, version_minor) != (1, 4) {
        return Err(CopcError::UnsupportedVersion {
            major: version_major,
            minor: version_minor,
        });
    }
    let bad = |field: &'static str, value: String| Err(CopcError::BadHeader { field, value });
    // LAZ sets bit 7 (and some writers bit 6) of the format byte to mark compression.
    let point_format = b.get(104).copied().unwrap_or(0) & 0x3f;
    let header = LasHeader {
        version_major,
        version_minor,
        header_size: u16_at(b, 94),
        offset_to_point_data: u32_at(b, 96),
        vlr_count: u32_at(b, 100),
        point_format,
        point_record_len: u16_at(b, 105),
        scale: dvec3_at(b, 131),
        offset: dvec3_at(b, 155),
        // Stored as max x, min x, max y, min y, max z, min z.
        max: DVec3::new(f64_at(b, 179), f64_at(b, 195), f64_at(b, 211)),
        min: DVec3::new(f64_at(b, 187), f64_at(b, 203), f64_at(b, 219)),
        evlr_offset: u64_at(b, 235),
        evlr_count: u32_at(b, 243),
        point_count: u64_at(b, 247),
    };
    if header.header_size < LAS14_HEADER_BYTES {
        return bad("header size", header.header_size.to_string());
    }
    match min_record_len(point_format) {
        None => {
            return bad(
                "point format",
                format!("{point_format}; COPC uses 6, 7 or 8"),
            );
        }
        Some(min) if header.point_record_len < min => {
            return bad(
                "point record length",
                format!("{} < {min}", header.point_record_len),
            );
        }
        Some(_) => {}
    }
    let scale_ok = header
        .scale
        .to_array()
        .iter()
        .all(|s| s.is_finite() && *s != 0.0);
    if !scale_ok || !header.offset.is_finite() {
        return bad(
            "scale/offset",
            format!("{} / {}", header.scale, header.offset),
        );
    }
    if !header.min.is_finite() || !header.max.is_finite() || header.min.cmpgt(header.max).any() {
        return bad("bounds", format!("{}..{}", header.min, header.max));
    }
    let point_data = u64::from(header.offset_to_point_data);
    if point_data < u64::from(header.header_size) || point_data > file_len {
        return bad("offset to point data", point_data.to_string());
    }
    Ok(header)
}

/// Walks the VLRs between the header and the point data; returns the COPC info and checks
/// that the laszip VLR is there.
pub(crate) fn read_vlrs<R: Read + Seek>(
    reader: &mut R,
    header: &LasHeader,
    file_len: u64,
) -> Result<CopcInfo, CopcError> {
    let end = u64::from(header.offset_to_point_data);
    let mut at = u64::from(header.header_size);
    let (mut info, mut laz) = (None, false);
    for index in 0..header.vlr_count {
        if at + VLR_HEADER_BYTES > end {
            return Err(CopcError::BadHeader {
                field: "VLRs",
                value: format!("VLR {index} at {at} runs into the point data at {end}"),
            });
        }
        let h = read_at(reader, at, VLR_HEADER_BYTES, "VLR header", file_len)?;
        let (user, record, len) = (&h[2..18], u16_at(&h, 18), u64::from(u16_at(&h, 20)));
        let payload = at + VLR_HEADER_BYTES;
        if payload + len > end {
            return Err(CopcError::BadHeader {
                field: "VLRs",
                value: format!("VLR {index} payload ends past the point data at {end}"),
            });
        }
        if user_id_is(user, b"copc") && record == 1 && info.is_none() {
            if len != COPC_INFO_BYTES {
                return Err(CopcError::BadCopcInfo("payload is not 160 bytes"));
            }
            info = Some(parse_info(&read_at(
                reader,
                payload,
                len,
                "COPC info",
                file_len,
            )?)?);
        }
        laz |= user_id_is(user, b"laszip encoded") && record == 22204;
        at = payload + len;
    }
    let info = info.ok_or(CopcError::MissingCopcInfo)?;
    if !laz {
        return Err(CopcError::MissingLazVlr);
    }
    Ok(info)
}

fn parse_info(b: &[u8]) -> Result<CopcInfo, CopcError> {
    let info = CopcInfo {
        center: dvec3_at(b, 0),
        halfsize: f64_at(b, 24),
        spacing: f64_at(b, 32),
        root_hier_offset: u64_at(b, 40),
        root_hier_size: u64_at(b, 48),
        gpstime_min: f64_at(b, 56),
        gpstime_max: f64_at(b, 64),
    };
    if !info.center.is_finite() {
        return Err(CopcError::BadCopcInfo("centre is not finite"));
    }
    if !(info.halfsize > 0.0 && info.halfsize.is_finite()) {
        return Err(CopcError::BadCopcInfo("halfsize is not positive"));
    }
    if !(info.spacing > 0.0 && info.spacing.is_finite()) {
        return Err(CopcError::BadCopcInfo("spacing is not positive"));
    }
    Ok(info)
}

/// The payload range of the hierarchy EVLR (user "copc", record 1000).
pub(crate) fn find_hierarchy_evlr<R: Read + Seek>(
    reader: &mut R,
    header: &LasHeader,
    file_len: u64,
) -> Result<Range<u64>, CopcError> {
    let mut at = header.evlr_offset;
    if header.evlr_count > 0 && at < u64::from(header.offset_to_point_data) {
        return Err(CopcError::BadHeader {
            field: "EVLR offset",
            value: at.to_string(),
        });
    }
    for _ in 0..header.evlr_count {
        let h = read_at(reader, at, EVLR_HEADER_BYTES, "EVLR header", file_len)?;
        let (user, record, len) = (&h[2..18], u16_at(&h, 18), u64_at(&h, 20));
        let payload = at + EVLR_HEADER_BYTES;
        let end = payload.checked_add(len).filter(|&e| e <= file_len);
        let Some(end) = end else {
            return Err(CopcError::Truncated {
                what: "EVLR",
                offset: payload,
                len,
                file_len,
            });
        };
        if user_id_is(user, b"copc") && record == 1000 {
            return Ok(payload..end);
        }
        at = end;
    }
    Err(CopcError::MissingHierarchy)
}
