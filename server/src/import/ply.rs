//! PLY reader (ASCII, binary little- and big-endian): vertex positions, normals and colours,
//! and faces with any list count/index types (fan-triangulated). Other elements, such as the
//! `range_grid` of the raw Stanford scans, are read past. Written by hand rather than with a
//! generic PLY crate so binary vertex data is read with a fixed row stride (fast for millions
//! of points) and so truncation errors can name the element and row.

use std::path::Path;

use super::ImportError;
use super::ply_header::{Element, Encoding, Header, PropertyKind, Scalar, parse_header};
use super::raw::RawCloud;
use super::text::{Lines, Tokens, malformed, read_file};

/// Reads a PLY file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let data = read_file(path)?;
    parse(path, &data)
}

/// Parses PLY bytes (exposed for tests that build files in memory).
pub(crate) fn parse(path: &Path, data: &[u8]) -> Result<RawCloud, ImportError> {
    let header = parse_header(path, data)?;
    let vertex_count = header
        .elements
        .iter()
        .find(|e| e.name == "vertex")
        .map(|e| e.count)
        .ok_or_else(|| malformed(path, "header declares no \"vertex\" element"))?;
    let mut body = Body::new(&header, data);
    let mut raw = RawCloud::default();
    for element in &header.elements {
        match element.name.as_str() {
            "vertex" => read_vertices(path, element, &mut body, &mut raw)?,
            "face" => read_faces(path, element, &mut body, vertex_count, &mut raw)?,
            _ => skip_element(path, element, &mut body)?,
        }
    }
    body.check_end(path)?;
    Ok(raw)
}

/// Cursor over the body: bytes for binary files, tokens for ASCII ones.
enum Body<'a> {
    Binary {
        data: &'a [u8],
        pos: usize,
        big_endian: bool,
    },
    Ascii(Tokens<'a>),
}

impl<'a> Body<'a> {
    fn new(header: &Header, data: &'a [u8]) -> Self {
        let rest = &data[header.body_offset.min(data.len())..];
        match header.encoding {
            Encoding::Ascii => {
                Body::Ascii(Tokens::new(Lines::after(rest, header.header_lines), false))
            }
            Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => Body::Binary {
                data,
                pos: header.body_offset,
                big_endian: header.encoding == Encoding::BinaryBigEndian,
            },
        }
    }

    /// Reads one value; the error text says where the data stopped or what was bad.
    fn read(&mut self, ty: Scalar, path: &Path) -> Result<f64, String> {
        match self {
            Body::Binary {
                data,
                pos,
                big_endian,
            } => {
                let value = read_binary(data, *pos, ty, *big_endian).ok_or_else(|| {
                    format!(
                        "file ends at byte {} (needs {} more)",
                        data.len(),
                        *pos + ty.size() - data.len()
                    )
                })?;
                *pos += ty.size();
                Ok(value)
            }
            Body::Ascii(tokens) => match tokens.next_token(path) {
                Ok(Some(token)) => token.parse::<f64>().map_err(|_| {
                    format!(
                        "expected a number at line {}, found {token:?}",
                        tokens.line_no()
                    )
                }),
                Ok(None) => Err(format!("file ends at line {}", tokens.line_no())),
                Err(e) => Err(e.to_string()),
            },
        }
    }

    /// After the last element nothing but whitespace may follow: data left over means the
    /// header's counts do not describe the body (e.g. a vertex count one too high reads the
    /// first face as a vertex, and every face after it misaligned).
    fn check_end(&mut self, path: &Path) -> Result<(), ImportError> {
        let left = match self {
            Body::Binary { data, pos, .. } => data.len().saturating_sub(*pos),
            Body::Ascii(tokens) => {
                let line = tokens.line_no();
                match tokens.next_token(path)? {
                    Some(token) => {
                        return Err(malformed(
                            path,
                            format!(
                                "data goes on after the last element (found {token:?} at line \
                                 {line}); the header's element counts do not match the body"
                            ),
                        ));
                    }
                    None => 0,
                }
            }
        };
        if left > 0 {
            return Err(malformed(
                path,
                format!(
                    "{left} bytes follow the last element; the header's element counts do not \
                     match the body"
                ),
            ));
        }
        Ok(())
    }

    /// Reads a list length, rejecting negative or fractional values.
    fn read_count(&mut self, ty: Scalar, path: &Path) -> Result<usize, String> {
        let value = self.read(ty, path)?;
        if value < 0.0 || value.fract() != 0.0 || value > u32::MAX as f64 {
            return Err(format!("bad list length {value}"));
        }
        Ok(value as usize)
    }
}

/// One binary scalar at `pos`, widened to f64; `None` past the end of the data.
fn read_binary(data: &[u8], pos: usize, ty: Scalar, big_endian: bool) -> Option<f64> {
    let bytes = data.get(pos..pos + ty.size())?;
    macro_rules! num {
        ($t:ty) => {{
            let array = bytes.try_into().ok()?;
            (if big_endian {
                <$t>::from_be_bytes(array)
            } else {
                <$t>::from_le_bytes(array)
            }) as f64
        }};
    }
    Some(match ty {
        Scalar::I8 => bytes[0] as i8 as f64,
        Scalar::U8 => bytes[0] as f64,
        Scalar::I16 => num!(i16),
        Scalar::U16 => num!(u16),
        Scalar::I32 => num!(i32),
        Scalar::U32 => num!(u32),
        Scalar::F32 => num!(f32),
        Scalar::F64 => num!(f64),
    })
}

/// What a vertex property feeds: position/normal/colour component (index 0..9) or nothing.
fn vertex_role(name: &str) -> Option<usize> {
    Some(match name {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        "nx" | "normal_x" => 3,
        "ny" | "normal_y" => 4,
        "nz" | "normal_z" => 5,
        "red" | "r" | "diffuse_red" => 6,
        "green" | "g" | "diffuse_green" => 7,
        "blue" | "b" | "diffuse_blue" => 8,
        _ => return None,
    })
}

/// Colour channel of any PLY type to 8 bits: floats are 0..1, 16-bit values are scaled down.
fn color_to_u8(value: f64, ty: Scalar) -> u8 {
    match ty {
        Scalar::F32 | Scalar::F64 => (value * 255.0).round().clamp(0.0, 255.0) as u8,
        Scalar::U16 => (value / 257.0).round().clamp(0.0, 255.0) as u8,
        _ => value.clamp(0.0, 255.0) as u8,
    }
}

fn read_vertices(
    path: &Path,
    element: &Element,
    body: &mut Body,
    raw: &mut RawCloud,
) -> Result<(), ImportError> {
    let mut roles: Vec<(Option<usize>, PropertyKind)> = Vec::new();
    let mut seen = [false; 9];
    let mut color_types = [Scalar::U8; 3];
    for property in &element.properties {
        let role = vertex_role(&property.name);
        if let (Some(r), PropertyKind::Scalar(ty)) = (role, property.kind) {
            seen[r] = true;
            if r >= 6 {
                color_types[r - 6] = ty;
            }
            roles.push((Some(r), property.kind));
        } else {
            roles.push((None, property.kind));
        }
    }
    if !(seen[0] && seen[1] && seen[2]) {
        return Err(malformed(
            path,
            "vertex element lacks one of the x, y, z properties",
        ));
    }
    let has_normals = seen[3] && seen[4] && seen[5];
    let has_colors = seen[6] && seen[7] && seen[8];
    let n = element.count;
    // Reserve no more than the data could hold, so a lying header cannot exhaust memory.
    let reserve = match body {
        Body::Binary { data, pos, .. } => n.min(data.len().saturating_sub(*pos) / 3),
        Body::Ascii(_) => n.min(1 << 20),
    };
    raw.positions.reserve(reserve);
    let mut normals = Vec::with_capacity(if has_normals { reserve } else { 0 });
    let mut colors = Vec::with_capacity(if has_colors { reserve } else { 0 });
    let fixed = element.fixed_row_bytes();
    let mut values = [0.0f64; 9];
    for row in 0..n {
        let row_result = match (&mut *body, fixed) {
            (
                Body::Binary {
                    data,
                    pos,
                    big_endian,
                },
                Some(stride),
            ) => {
                // Fast path: every property is a scalar, so the row has a fixed size.
                read_fixed_row(data, pos, stride, *big_endian, &roles, &mut values)
            }
            (body, _) => read_general_row(body, path, &roles, &mut values),
        };
        row_result.map_err(|problem| row_error(path, "vertex", row, n, &problem))?;
        raw.positions.push([values[0], values[1], values[2]]);
        if has_normals {
            normals.push([values[3] as f32, values[4] as f32, values[5] as f32]);
        }
        if has_colors {
            colors.push([0, 1, 2].map(|c| color_to_u8(values[6 + c], color_types[c])));
        }
    }
    raw.normals = has_normals.then_some(normals);
    raw.colors = has_colors.then_some(colors);
    Ok(())
}

fn read_fixed_row(
    data: &[u8],
    pos: &mut usize,
    stride: usize,
    big_endian: bool,
    roles: &[(Option<usize>, PropertyKind)],
    values: &mut [f64; 9],
) -> Result<(), String> {
    if *pos + stride > data.len() {
        return Err(format!(
            "file ends at byte {} (row needs {stride} bytes from byte {})",
            data.len(),
            *pos
        ));
    }
    let mut at = *pos;
    for &(role, kind) in roles {
        if let PropertyKind::Scalar(ty) = kind {
            if let Some(r) = role {
                values[r] = read_binary(data, at, ty, big_endian).unwrap_or(0.0);
            }
            at += ty.size();
        }
    }
    *pos += stride;
    Ok(())
}

fn read_general_row(
    body: &mut Body,
    path: &Path,
    roles: &[(Option<usize>, PropertyKind)],
    values: &mut [f64; 9],
) -> Result<(), String> {
    for &(role, kind) in roles {
        match kind {
            PropertyKind::Scalar(ty) => {
                let value = body.read(ty, path)?;
                if let Some(r) = role {
                    values[r] = value;
                }
            }
            PropertyKind::List { count, item } => {
                for _ in 0..body.read_count(count, path)? {
                    body.read(item, path)?;
                }
            }
        }
    }
    Ok(())
}

fn row_error(path: &Path, element: &str, row: usize, count: usize, problem: &str) -> ImportError {
    malformed(
        path,
        format!("element {element}, row {row} of {count}: {problem}"),
    )
}

fn read_faces(
    path: &Path,
    element: &Element,
    body: &mut Body,
    vertex_count: usize,
    raw: &mut RawCloud,
) -> Result<(), ImportError> {
    let index_property = element
        .properties
        .iter()
        .position(|p| {
            matches!(p.kind, PropertyKind::List { .. })
                && (p.name == "vertex_indices" || p.name == "vertex_index")
        })
        .ok_or_else(|| malformed(path, "face element has no vertex_indices list"))?;
    let n = element.count;
    raw.faces.reserve(n.min(1 << 24));
    let mut corners: Vec<u32> = Vec::new();
    for row in 0..n {
        for (p, property) in element.properties.iter().enumerate() {
            let problem = match property.kind {
                PropertyKind::Scalar(ty) => body.read(ty, path).err(),
                PropertyKind::List { count, item } => {
                    read_index_list(body, path, count, item, vertex_count, &mut corners).err()
                }
            };
            if let Some(problem) = problem {
                return Err(row_error(path, "face", row, n, &problem));
            }
            if p == index_property {
                if corners.len() < 3 {
                    raw.dropped_faces += 1;
                }
                for i in 1..corners.len().saturating_sub(1) {
                    raw.faces.push([corners[0], corners[i], corners[i + 1]]);
                }
            }
        }
    }
    Ok(())
}

/// Reads one index list into `corners`, checking each index against the vertex count.
fn read_index_list(
    body: &mut Body,
    path: &Path,
    count: Scalar,
    item: Scalar,
    vertex_count: usize,
    corners: &mut Vec<u32>,
) -> Result<(), String> {
    corners.clear();
    let len = body.read_count(count, path)?;
    for _ in 0..len {
        let index = body.read(item, path)?;
        if item.is_float() || index < 0.0 || index >= vertex_count as f64 {
            return Err(format!(
                "vertex index {index} out of range 0..{vertex_count}"
            ));
        }
        corners.push(index as u32);
    }
    Ok(())
}

fn skip_element(path: &Path, element: &Element, body: &mut Body) -> Result<(), ImportError> {
    let n = element.count;
    if let (Body::Binary { data, pos, .. }, Some(stride)) = (&mut *body, element.fixed_row_bytes())
    {
        let needed = stride.saturating_mul(n);
        if pos.saturating_add(needed) > data.len() {
            let row = (data.len() - (*pos).min(data.len())) / stride.max(1);
            return Err(row_error(
                path,
                &element.name,
                row,
                n,
                "file ends inside this row",
            ));
        }
        *pos += needed;
        return Ok(());
    }
    let roles: Vec<(Option<usize>, PropertyKind)> =
        element.properties.iter().map(|p| (None, p.kind)).collect();
    let mut values = [0.0; 9];
    for row in 0..n {
        read_general_row(body, path, &roles, &mut values)
            .map_err(|problem| row_error(path, &element.name, row, n, &problem))?;
    }
    Ok(())
}
