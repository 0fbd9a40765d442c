//! Wavefront OBJ reader: `v` (with optional `r g b` after x y z), `vn`, and `f` records whose
//! corners are `v`, `v/vt`, `v//vn` or `v/vt/vn`, with negative (relative) indices; polygons are
//! fan-triangulated. Everything else (`vt`, groups, materials, lines) is skipped. A streaming
//! line parser rather than a loader crate: it needs no re-indexing and reports line numbers.

use std::path::Path;

use super::ImportError;
use super::raw::RawCloud;
use super::text::{Lines, malformed, parse_f64s, read_file, unit_to_u8};

/// Reads an OBJ file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let data = read_file(path)?;
    parse(path, &data)
}

/// Parses OBJ text.
pub(crate) fn parse(path: &Path, data: &[u8]) -> Result<RawCloud, ImportError> {
    let mut raw = RawCloud::default();
    let mut colors: Vec<[u8; 3]> = Vec::new();
    let mut file_normals: Vec<[f32; 3]> = Vec::new();
    // Per-vertex normal taken from face corners that name one (`v//vn`).
    let mut corner_normals: Vec<u32> = Vec::new();
    let mut corners: Vec<(u32, Option<u32>)> = Vec::new();
    let mut lines = Lines::new(data);
    let mut declared = Declared::default();
    let mut polygons = 0usize;
    while let Some(line) = lines.next_line(path)? {
        let line_no = lines.line_no();
        if let Some(comment) = line.trim_start().strip_prefix('#') {
            declared.read_comment(comment);
            continue;
        }
        let line = line.split('#').next().unwrap_or("");
        let mut fields = line.split_ascii_whitespace();
        let Some(keyword) = fields.next() else {
            continue;
        };
        let fields: Vec<&str> = fields.collect();
        match keyword {
            "v" => {
                let p = parse_f64s::<3>(path, &fields, "vertex x y z", line_no)?;
                raw.positions.push(p);
                // Vertex colours are an extension: "v x y z r g b" with channels in 0..1.
                if fields.len() >= 6 {
                    let c = parse_f64s::<6>(path, &fields, "vertex x y z r g b", line_no)?;
                    colors.resize(raw.positions.len() - 1, [0; 3]);
                    colors.push([unit_to_u8(c[3]), unit_to_u8(c[4]), unit_to_u8(c[5])]);
                }
            }
            "vn" => {
                let n = parse_f64s::<3>(path, &fields, "normal x y z", line_no)?;
                file_normals.push(n.map(|c| c as f32));
            }
            "f" => {
                polygons += 1;
                corners.clear();
                for field in &fields {
                    corners.push(parse_corner(
                        path,
                        field,
                        line_no,
                        raw.positions.len(),
                        file_normals.len(),
                    )?);
                }
                if corners.len() < 3 {
                    raw.dropped_faces += 1;
                    continue;
                }
                for &(v, vn) in &corners {
                    if let Some(vn) = vn {
                        if corner_normals.len() <= v as usize {
                            corner_normals.resize(raw.positions.len(), u32::MAX);
                        }
                        corner_normals[v as usize] = vn;
                    }
                }
                for i in 1..corners.len() - 1 {
                    raw.faces
                        .push([corners[0].0, corners[i].0, corners[i + 1].0]);
                }
            }
            _ => {}
        }
    }
    declared.check(path, raw.positions.len(), polygons)?;
    if !colors.is_empty() {
        colors.resize(raw.positions.len(), [0; 3]);
        raw.colors = Some(colors);
    }
    raw.normals = vertex_normals(raw.positions.len(), &file_normals, &corner_normals);
    Ok(raw)
}

/// Element counts some writers (MeshLab) state in header comments (`# Vertices: N`,
/// `# Faces: N`). OBJ has no other way to tell a truncated file from a shorter one.
#[derive(Default)]
struct Declared {
    vertices: Option<usize>,
    faces: Option<usize>,
}

impl Declared {
    fn read_comment(&mut self, comment: &str) {
        let Some((key, value)) = comment.split_once(':') else {
            return;
        };
        let value = value.trim().parse().ok();
        match key.trim().to_ascii_lowercase().as_str() {
            "vertices" => self.vertices = value,
            "faces" => self.faces = value,
            _ => {}
        }
    }

    fn check(&self, path: &Path, vertices: usize, faces: usize) -> Result<(), ImportError> {
        for (what, declared, found) in [
            ("vertices", self.vertices, vertices),
            ("faces", self.faces, faces),
        ] {
            if let Some(declared) = declared.filter(|&d| d != found) {
                return Err(malformed(
                    path,
                    format!(
                        "the header comment declares {declared} {what}, the file has {found} \
                         (truncated?)"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// File normals per vertex: through face corners when they name normals, else one-to-one when
/// the counts match; vertices left without one get a zero ("compute it").
fn vertex_normals(
    vertex_count: usize,
    file_normals: &[[f32; 3]],
    corner_normals: &[u32],
) -> Option<Vec<[f32; 3]>> {
    if file_normals.is_empty() {
        return None;
    }
    if corner_normals.is_empty() {
        return (file_normals.len() == vertex_count).then(|| file_normals.to_vec());
    }
    let mut normals = vec![[0.0; 3]; vertex_count];
    for (normal, &index) in normals.iter_mut().zip(corner_normals) {
        if let Some(n) = file_normals.get(index as usize) {
            *normal = *n;
        }
    }
    Some(normals)
}

/// Parses one face corner `v[/vt[/vn]]` into 0-based vertex and normal indices.
fn parse_corner(
    path: &Path,
    field: &str,
    line_no: usize,
    vertex_count: usize,
    normal_count: usize,
) -> Result<(u32, Option<u32>), ImportError> {
    let mut parts = field.split('/');
    let vertex = resolve(
        path,
        parts.next().unwrap_or(""),
        line_no,
        vertex_count,
        "vertex",
    )?;
    let _texture = parts.next();
    let normal = match parts.next() {
        Some(text) if !text.is_empty() => {
            Some(resolve(path, text, line_no, normal_count, "normal")?)
        }
        _ => None,
    };
    Ok((vertex, normal))
}

/// Resolves a 1-based (or negative, counted back from the last) index against `count`.
fn resolve(
    path: &Path,
    text: &str,
    line_no: usize,
    count: usize,
    what: &str,
) -> Result<u32, ImportError> {
    let index: i64 = text.parse().map_err(|_| {
        malformed(
            path,
            format!("expected a {what} index at line {line_no}, found {text:?}"),
        )
    })?;
    let resolved = if index > 0 {
        index - 1
    } else {
        count as i64 + index
    };
    if index == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(malformed(
            path,
            format!("{what} index {index} at line {line_no} is out of range (1..={count} so far)"),
        ));
    }
    Ok(resolved as u32)
}
