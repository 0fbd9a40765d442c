//! Reader of the Newell teaset `.bpt` format (1991 text release, see its README.orig):
//!
//! ```text
//! N                       number of patches
//! i1,i2,...,i16           N lines: one-based control-point indices of a bicubic patch,
//!                         row-major: control point (r, c) is entry 4r + c
//! V                       number of vertices
//! x,y,z                   V lines
//! ```
//!
//! Fields may be separated by commas and/or blanks; blank lines are skipped. Anything else —
//! a missing line, a wrong field count, an index of 0 or above V, a coordinate that is not a
//! finite number, extra content after the vertices — is a [`DpError::PatchFormat`] naming the
//! line, never a panic.

use std::path::Path;

use super::bezier::BezierPatch;
use super::error::DpError;

/// The bicubic patches of one model, control points in model units.
#[derive(Clone, Debug, Default)]
pub struct PatchSet {
    pub patches: Vec<BezierPatch>,
}

/// Reads a `.bpt` file.
pub fn read_bpt(path: &Path) -> Result<PatchSet, DpError> {
    parse_bpt(&std::fs::read_to_string(path)?)
}

/// Parses `.bpt` text.
pub fn parse_bpt(text: &str) -> Result<PatchSet, DpError> {
    let err = |line: usize, message: String| DpError::PatchFormat { line, message };
    // Where the file ends, for "expected more" messages.
    let end_line = text.lines().count().max(1);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    let mut next_line = |what: &str| {
        lines
            .next()
            .ok_or_else(|| err(end_line, format!("file ends where {what} was expected")))
    };
    let (line, count_text) = next_line("the patch count")?;
    let patch_count = parse_count(count_text).map_err(|m| err(line, m))?;
    let mut indices = Vec::with_capacity(patch_count.min(1 << 16));
    for k in 0..patch_count {
        let (line, row_text) = next_line(&format!("patch {} of {patch_count}", k + 1))?;
        let fields = split_fields(row_text);
        if fields.len() != 16 {
            return Err(err(
                line,
                format!("patch line has {} indices, expected 16", fields.len()),
            ));
        }
        let mut row = [0usize; 16];
        for (slot, field) in row.iter_mut().zip(&fields) {
            *slot = field
                .parse::<usize>()
                .map_err(|_| err(line, format!("index {field:?} is not a positive integer")))?;
            if *slot == 0 {
                return Err(err(line, "index 0: indices are one-based".into()));
            }
        }
        indices.push((line, row));
    }
    let (line, count_text) = next_line("the vertex count")?;
    let vertex_count = parse_count(count_text).map_err(|m| err(line, m))?;
    let mut vertices = Vec::with_capacity(vertex_count.min(1 << 20));
    for k in 0..vertex_count {
        let (line, vertex_text) = next_line(&format!("vertex {} of {vertex_count}", k + 1))?;
        let fields = split_fields(vertex_text);
        if fields.len() != 3 {
            return Err(err(
                line,
                format!("vertex line has {} fields, expected 3", fields.len()),
            ));
        }
        let mut xyz = [0f64; 3];
        for (slot, field) in xyz.iter_mut().zip(&fields) {
            *slot = field
                .parse::<f64>()
                .map_err(|_| err(line, format!("coordinate {field:?} is not a number")))?;
            if !slot.is_finite() {
                return Err(err(line, format!("coordinate {field:?} is not finite")));
            }
        }
        vertices.push(xyz);
    }
    if let Ok((line, _)) = next_line("nothing") {
        return Err(err(line, "unexpected content after the last vertex".into()));
    }
    let mut patches = Vec::with_capacity(indices.len());
    for (line, row) in indices {
        let mut control = [[0f64; 3]; 16];
        for (slot, &index) in control.iter_mut().zip(&row) {
            *slot = *vertices.get(index - 1).ok_or_else(|| {
                err(
                    line,
                    format!("index {index} is above the vertex count {vertex_count}"),
                )
            })?;
        }
        patches.push(BezierPatch { control });
    }
    Ok(PatchSet { patches })
}

fn parse_count(text: &str) -> Result<usize, String> {
    let fields = split_fields(text);
    match fields.as_slice() {
        [one] => one
            .parse::<usize>()
            .map_err(|_| format!("count {one:?} is not a non-negative integer")),
        _ => Err(format!("expected a single count, found {:?}", text)),
    }
}

fn split_fields(text: &str) -> Vec<&str> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|f| !f.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimal() -> String {
        let mut text = String::from("1\n");
        text.push_str(
            &(1..=16)
                .map(|i| i.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
        text.push_str("\n16\n");
        for i in 0..16 {
            text.push_str(&format!("{}, {}, 0.0\n", i % 4, i / 4));
        }
        text
    }

    #[test]
    fn parses_a_minimal_file() {
        let set = parse_bpt(&minimal()).unwrap();
        assert_eq!(set.patches.len(), 1);
        assert_eq!(set.patches[0].control[5], [1.0, 1.0, 0.0]);
    }

    #[test]
    fn malformed_files_name_the_line() {
        let cases = [
            (
                minimal().replace("\n16\n", "\n15\n"),
                "after the last vertex",
            ),
            (
                minimal().replacen("16\n", "17\n", 1),
                "above the vertex count",
            ),
            (minimal().replacen(",16\n", ",0\n", 1), "one-based"),
            (
                minimal().replacen("0, 0, 0.0", "NaN, 0, 0.0", 1),
                "not finite",
            ),
            (
                minimal().replacen("1, 0, 0.0", "1, zero, 0.0", 1),
                "not a number",
            ),
            (minimal()[..minimal().len() - 20].to_string(), "file ends"),
            (minimal().replacen("1,2,3,", "1,2,", 1), "15 indices"),
            (String::new(), "patch count"),
        ];
        for (text, needle) in cases {
            match parse_bpt(&text) {
                Err(DpError::PatchFormat { message, .. }) => {
                    assert!(message.contains(needle), "{message:?} lacks {needle:?}")
                }
                other => panic!("expected a format error containing {needle:?}, got {other:?}"),
            }
        }
    }
}
