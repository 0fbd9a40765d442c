//! Plain-text point lists (`.xyz`, `.txt`): one point per line, fields separated by spaces,
//! tabs or commas; `#` and `//` lines are comments. Columns: `x y z`, `x y z nx ny nz`,
//! `x y z r g b`, or `x y z nx ny nz r g b` (9 or more). Other column counts use x y z only.
//! With six columns the last three are normals when every row has unit length (±10 %) and
//! colours otherwise (0..255, or 0..1 when no value exceeds 1).

use std::path::Path;

use super::ImportError;
use super::raw::RawCloud;
use super::text::{Lines, malformed, parse_f64s, read_file, unit_to_u8};

/// Reads an XYZ text file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let data = read_file(path)?;
    parse(path, &data)
}

/// Parses XYZ text.
pub(crate) fn parse(path: &Path, data: &[u8]) -> Result<RawCloud, ImportError> {
    let mut raw = RawCloud::default();
    let mut extras: Vec<[f64; 6]> = Vec::new();
    let mut columns = None;
    let mut lines = Lines::new(data);
    let mut fields: Vec<&str> = Vec::new();
    while let Some(line) = lines.next_line(path)? {
        let line_no = lines.line_no();
        let trimmed = line.trim_start();
        if trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with("//") {
            continue;
        }
        fields.clear();
        fields.extend(
            trimmed
                .split(|c: char| c.is_ascii_whitespace() || c == ',')
                .filter(|f| !f.is_empty()),
        );
        let expected = *columns.get_or_insert(fields.len());
        if fields.len() < expected.min(9) || fields.len() < 3 {
            return Err(malformed(
                path,
                format!(
                    "expected {} values at line {line_no} (as on the first data line), found {}",
                    expected.clamp(3, 9),
                    fields.len()
                ),
            ));
        }
        raw.positions
            .push(parse_f64s::<3>(path, &fields, "x y z", line_no)?);
        match expected {
            6 => {
                let v = parse_f64s::<6>(path, &fields, "x y z and three attributes", line_no)?;
                extras.push([v[3], v[4], v[5], 0.0, 0.0, 0.0]);
            }
            c if c >= 9 => {
                let v = parse_f64s::<9>(path, &fields, "x y z nx ny nz r g b", line_no)?;
                extras.push([v[3], v[4], v[5], v[6], v[7], v[8]]);
            }
            _ => {}
        }
    }
    match columns {
        Some(6) => {
            let unit = extras.iter().all(|e| {
                let len = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                (0.9..=1.1).contains(&len)
            });
            if unit {
                raw.normals = Some(
                    extras
                        .iter()
                        .map(|e| [e[0] as f32, e[1] as f32, e[2] as f32])
                        .collect(),
                );
            } else {
                raw.colors = Some(colors(path, extras.iter().map(|e| [e[0], e[1], e[2]]))?);
            }
        }
        Some(c) if c >= 9 => {
            raw.normals = Some(
                extras
                    .iter()
                    .map(|e| [e[0] as f32, e[1] as f32, e[2] as f32])
                    .collect(),
            );
            raw.colors = Some(colors(path, extras.iter().map(|e| [e[3], e[4], e[5]]))?);
        }
        _ => {}
    }
    Ok(raw)
}

/// Colour columns to 8 bits: 0..1 floats when nothing exceeds 1, else 0..255.
fn colors(
    path: &Path,
    rows: impl Iterator<Item = [f64; 3]> + Clone,
) -> Result<Vec<[u8; 3]>, ImportError> {
    let max = rows.clone().flatten().fold(0.0f64, f64::max);
    let min = rows.clone().flatten().fold(0.0f64, f64::min);
    if max > 255.0 || min < 0.0 {
        return Err(malformed(
            path,
            format!(
                "colour columns hold values in {min}..{max}; expected 0..255 or 0..1 (or unit normals)"
            ),
        ));
    }
    let scale = if max <= 1.0 { 1.0 } else { 1.0 / 255.0 };
    Ok(rows.map(|c| c.map(|v| unit_to_u8(v * scale))).collect())
}
