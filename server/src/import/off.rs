//! OFF reader with the `C` (colour), `N` (normal) prefixes: `OFF`, `COFF`, `NOFF`, `CNOFF`,
//! `NCOFF`. Header counts may follow the keyword on the same line; `#` starts a comment.
//! Vertex records are one per line (the extra fields after x y z then say what they are); faces
//! are `n i0 .. i(n-1)` followed by an optional face colour, fan-triangulated.

use std::path::Path;

use super::ImportError;
use super::raw::RawCloud;
use super::text::{Lines, malformed, parse_f64s, parse_number, read_file, unit_to_u8};

/// Reads an OFF file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let data = read_file(path)?;
    parse(path, &data)
}

/// Next non-empty line with its comment removed, split into fields, with its line number.
fn next_record<'a>(
    path: &Path,
    lines: &mut Lines<'a>,
) -> Result<Option<(usize, Vec<&'a str>)>, ImportError> {
    while let Some(line) = lines.next_line(path)? {
        let line = line.split('#').next().unwrap_or("");
        let fields: Vec<&str> = line.split_ascii_whitespace().collect();
        if !fields.is_empty() {
            return Ok(Some((lines.line_no(), fields)));
        }
    }
    Ok(None)
}

/// Parses OFF text.
pub(crate) fn parse(path: &Path, data: &[u8]) -> Result<RawCloud, ImportError> {
    let mut lines = Lines::new(data);
    let Some((line_no, mut fields)) = next_record(path, &mut lines)? else {
        return Err(malformed(path, "empty file (expected an OFF header)"));
    };
    let keyword = fields.remove(0);
    let Some(variant) = keyword.strip_suffix("OFF") else {
        return Err(malformed(
            path,
            format!("expected OFF on line {line_no}, found {keyword:?}"),
        ));
    };
    let has_colors = variant.contains('C');
    let has_normals = variant.contains('N');
    if variant.chars().any(|c| c != 'C' && c != 'N') {
        return Err(malformed(
            path,
            format!(
                "unsupported OFF variant {keyword:?} at line {line_no} (only C and N prefixes)"
            ),
        ));
    }
    let (counts_line, counts) = if fields.is_empty() {
        next_record(path, &mut lines)?
            .ok_or_else(|| malformed(path, "file ends before the vertex/face counts"))?
    } else {
        (line_no, fields)
    };
    if counts.len() < 2 {
        return Err(malformed(
            path,
            format!("expected vertex and face counts at line {counts_line}"),
        ));
    }
    let vertex_count: usize = parse_number(path, counts[0], "vertex count", counts_line)?;
    let face_count: usize = parse_number(path, counts[1], "face count", counts_line)?;
    let mut raw = RawCloud::default();
    raw.positions.reserve(vertex_count.min(data.len() / 6));
    let mut normals = Vec::new();
    let mut colors_f64: Vec<[f64; 3]> = Vec::new();
    let normal_at = 3;
    let color_at = if has_normals { 6 } else { 3 };
    for v in 0..vertex_count {
        let (line_no, fields) = next_record(path, &mut lines)?
            .ok_or_else(|| malformed(path, format!("file ends at vertex {v} of {vertex_count}")))?;
        raw.positions
            .push(parse_f64s::<3>(path, &fields, "vertex x y z", line_no)?);
        if has_normals {
            let n = parse_f64s::<3>(
                path,
                &fields[normal_at.min(fields.len())..],
                "vertex normal",
                line_no,
            )?;
            normals.push(n.map(|c| c as f32));
        }
        if has_colors {
            colors_f64.push(parse_f64s::<3>(
                path,
                &fields[color_at.min(fields.len())..],
                "vertex colour r g b",
                line_no,
            )?);
        }
    }
    raw.faces.reserve(face_count.min(data.len() / 6));
    let mut corners: Vec<u32> = Vec::new();
    for f in 0..face_count {
        let (line_no, fields) = next_record(path, &mut lines)?
            .ok_or_else(|| malformed(path, format!("file ends at face {f} of {face_count}")))?;
        let n: usize = parse_number(path, fields[0], "face corner count", line_no)?;
        if n >= fields.len() {
            return Err(malformed(
                path,
                format!(
                    "face {f} at line {line_no}: expected {n} indices, found {}",
                    fields.len() - 1
                ),
            ));
        }
        corners.clear();
        for field in &fields[1..=n] {
            let index: usize = parse_number(path, field, "vertex index", line_no)?;
            if index >= vertex_count {
                return Err(malformed(
                    path,
                    format!(
                        "face {f} at line {line_no}: vertex index {index} out of range 0..{vertex_count}"
                    ),
                ));
            }
            corners.push(index as u32);
        }
        if n < 3 {
            raw.dropped_faces += 1;
        }
        for i in 1..n.saturating_sub(1) {
            raw.faces.push([corners[0], corners[i], corners[i + 1]]);
        }
    }
    if has_normals {
        raw.normals = Some(normals);
    }
    if has_colors {
        // Colours are integers 0..255 or floats 0..1; the largest value tells which.
        let max = colors_f64.iter().flatten().fold(0.0f64, |m, &c| m.max(c));
        let scale = if max <= 1.0 { 1.0 } else { 1.0 / 255.0 };
        raw.colors = Some(
            colors_f64
                .iter()
                .map(|c| c.map(|v| unit_to_u8(v * scale)))
                .collect(),
        );
    }
    Ok(raw)
}
