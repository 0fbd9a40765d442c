//! PCL's PCD reader: header (FIELDS/SIZE/TYPE/COUNT/WIDTH/HEIGHT/POINTS/DATA) and the three
//! data encodings: `ascii`, `binary` (row-major records) and `binary_compressed` (LZF over the
//! column-major layout). Reads x y z, normal_x/y/z and packed `rgb`/`rgba` (F4 or U4).

use std::path::Path;

use super::ImportError;
use super::raw::RawCloud;
use super::text::{Lines, malformed, parse_number, read_file};

/// Largest expansion LZF can achieve (a 3-byte back reference yields up to 264 bytes); a header
/// claiming more is lying, and is refused before any allocation.
const LZF_MAX_RATIO: usize = 100;

#[derive(Clone, Debug)]
struct Field {
    name: String,
    size: usize,
    kind: char,
    count: usize,
    /// Byte offset of the field inside a row-major record.
    offset: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Binary,
    BinaryCompressed,
}

/// Reads a PCD file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let data = read_file(path)?;
    parse(path, &data)
}

/// Parses PCD bytes.
pub(crate) fn parse(path: &Path, data: &[u8]) -> Result<RawCloud, ImportError> {
    let mut lines = Lines::new(data);
    let mut names: Vec<String> = Vec::new();
    let (mut sizes, mut kinds, mut counts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut width, mut height, mut points) = (None, 1usize, None);
    let encoding = loop {
        let Some(line) = lines.next_line(path)? else {
            return Err(malformed(path, "header ends without a DATA line"));
        };
        let line_no = lines.line_no();
        let mut words = line
            .split('#')
            .next()
            .unwrap_or("")
            .split_ascii_whitespace();
        let Some(key) = words.next() else { continue };
        let values: Vec<&str> = words.collect();
        let numbers = |what: &str| -> Result<Vec<usize>, ImportError> {
            values
                .iter()
                .map(|v| parse_number(path, v, what, line_no))
                .collect()
        };
        match key.to_ascii_uppercase().as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = values.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = numbers("field size")?,
            "COUNT" => counts = numbers("field count")?,
            "TYPE" => {
                kinds = values
                    .iter()
                    .map(|s| s.chars().next().unwrap_or('?'))
                    .collect()
            }
            "WIDTH" => {
                width = Some(parse_number::<usize>(
                    path,
                    values.first().unwrap_or(&""),
                    "WIDTH",
                    line_no,
                )?)
            }
            "HEIGHT" => {
                height = parse_number(path, values.first().unwrap_or(&""), "HEIGHT", line_no)?
            }
            "POINTS" => {
                points = Some(parse_number::<usize>(
                    path,
                    values.first().unwrap_or(&""),
                    "POINTS",
                    line_no,
                )?)
            }
            "DATA" => {
                break match values.first().copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary") => Encoding::Binary,
                    Some("binary_compressed") => Encoding::BinaryCompressed,
                    other => {
                        return Err(malformed(
                            path,
                            format!("unknown DATA kind {other:?} at line {line_no}"),
                        ));
                    }
                };
            }
            other => {
                return Err(malformed(
                    path,
                    format!("unknown header key {other:?} at line {line_no}"),
                ));
            }
        }
    };
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if names.is_empty()
        || sizes.len() != names.len()
        || kinds.len() != names.len()
        || counts.len() != names.len()
    {
        return Err(malformed(
            path,
            "FIELDS, SIZE, TYPE and COUNT must list the same number of fields",
        ));
    }
    let mut fields = Vec::with_capacity(names.len());
    let mut offset = 0usize;
    for (i, name) in names.into_iter().enumerate() {
        if !matches!(
            (kinds[i], sizes[i]),
            ('F', 4 | 8) | ('U' | 'I', 1 | 2 | 4 | 8)
        ) {
            return Err(malformed(
                path,
                format!(
                    "field {name}: unsupported TYPE {} SIZE {}",
                    kinds[i], sizes[i]
                ),
            ));
        }
        if !(1..=1 << 16).contains(&counts[i]) {
            return Err(malformed(
                path,
                format!("field {name}: COUNT {} is not in 1..=65536", counts[i]),
            ));
        }
        fields.push(Field {
            name,
            size: sizes[i],
            kind: kinds[i],
            count: counts[i],
            offset,
        });
        offset += sizes[i] * counts[i];
    }
    let stride = offset;
    let n = points
        .or(width.and_then(|w| w.checked_mul(height)))
        .ok_or_else(|| malformed(path, "header gives neither POINTS nor WIDTH"))?;
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let xyz = [find("x"), find("y"), find("z")];
    let [Some(x), Some(y), Some(z)] = xyz else {
        return Err(malformed(path, "FIELDS lacks one of x, y, z"));
    };
    let normal = match [find("normal_x"), find("normal_y"), find("normal_z")] {
        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
        _ => None,
    };
    let rgb = find("rgb").or(find("rgba"));
    let body_start = lines.byte_offset();
    let columns = Columns {
        fields: &fields,
        xyz: [x, y, z],
        normal,
        rgb,
    };
    match encoding {
        Encoding::Ascii => columns.read_ascii(path, lines, n),
        Encoding::Binary => {
            let needed = n.saturating_mul(stride);
            let body = &data[body_start..];
            if body.len() < needed {
                let row = body.len() / stride.max(1);
                return Err(malformed(
                    path,
                    format!(
                        "binary data ends at byte {} inside point {row} of {n} (needs {needed} bytes from byte {body_start})",
                        data.len()
                    ),
                ));
            }
            // A line break after the records is tolerated; more means the body is something
            // else (an ASCII body declared binary is two to three times as long).
            let extra = body.len() - needed;
            if extra > 2 {
                return Err(malformed(
                    path,
                    format!(
                        "binary data of {n} points of {stride} bytes has {extra} bytes after it \
                         (from byte {body_start}): is the body really DATA binary?"
                    ),
                ));
            }
            Ok(columns.read_binary(n, |f, i| {
                &body[i * stride + fields[f].offset..][..fields[f].size]
            }))
        }
        Encoding::BinaryCompressed => {
            let body = decompress(
                path,
                &data[body_start..],
                body_start,
                n.saturating_mul(stride),
            )?;
            // Column-major: all values of field 0, then all of field 1, ...
            let column_start: Vec<usize> = fields.iter().map(|f| f.offset * n).collect();
            Ok(columns.read_binary(n, |f, i| {
                let field = &fields[f];
                &body[column_start[f] + i * field.size * field.count..][..field.size]
            }))
        }
    }
}

/// Undoes `binary_compressed`: two little-endian u32 sizes, then LZF data.
fn decompress(
    path: &Path,
    body: &[u8],
    body_start: usize,
    expected: usize,
) -> Result<Vec<u8>, ImportError> {
    let word = |at: usize| {
        body.get(at..at + 4)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
    };
    let (Some(compressed), Some(uncompressed)) = (word(0), word(4)) else {
        return Err(malformed(
            path,
            format!("binary_compressed data ends before its two size words at byte {body_start}"),
        ));
    };
    let (compressed, uncompressed) = (compressed as usize, uncompressed as usize);
    if uncompressed != expected {
        return Err(malformed(
            path,
            format!(
                "binary_compressed says {uncompressed} bytes uncompressed, the header implies {expected}"
            ),
        ));
    }
    let Some(payload) = body.get(8..8 + compressed) else {
        return Err(malformed(
            path,
            format!(
                "binary_compressed data ends at byte {} (expected {compressed} compressed bytes from byte {})",
                body_start + body.len(),
                body_start + 8
            ),
        ));
    };
    if expected == 0 {
        return Ok(Vec::new());
    }
    if uncompressed > compressed.saturating_mul(LZF_MAX_RATIO) + 1024 {
        return Err(malformed(
            path,
            format!(
                "binary_compressed sizes are impossible ({compressed} -> {uncompressed} bytes)"
            ),
        ));
    }
    match lzf::decompress(payload, uncompressed) {
        Ok(out) if out.len() == uncompressed => Ok(out),
        Ok(out) => Err(malformed(
            path,
            format!("LZF data gave {} bytes, expected {uncompressed}", out.len()),
        )),
        Err(e) => Err(malformed(
            path,
            format!("LZF data from byte {} is corrupt: {e:?}", body_start + 8),
        )),
    }
}

/// Which fields feed which attribute.
struct Columns<'f> {
    fields: &'f [Field],
    xyz: [usize; 3],
    normal: Option<[usize; 3]>,
    rgb: Option<usize>,
}

/// One binary value widened to f64.
fn binary_value(bytes: &[u8], kind: char) -> f64 {
    let mut word = [0u8; 8];
    word[..bytes.len().min(8)].copy_from_slice(&bytes[..bytes.len().min(8)]);
    let u = u64::from_le_bytes(word);
    match (kind, bytes.len()) {
        ('F', 4) => f32::from_bits(u as u32) as f64,
        ('F', _) => f64::from_bits(u),
        ('I', 1) => u as u8 as i8 as f64,
        ('I', 2) => u as u16 as i16 as f64,
        ('I', 4) => u as u32 as i32 as f64,
        ('I', _) => u as i64 as f64,
        _ => u as f64,
    }
}

/// Upper bound on the rows left in an ASCII body (a row takes at least 6 bytes), so a lying
/// POINTS value cannot make us reserve too much.
fn lines_len_hint(lines: &Lines) -> usize {
    lines.remaining_bytes() / 6
}

/// The packed 0x00RRGGBB colour word of an `rgb`/`rgba` field.
fn packed_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

impl Columns<'_> {
    fn read_binary<'b>(&self, n: usize, value: impl Fn(usize, usize) -> &'b [u8]) -> RawCloud {
        let mut raw = RawCloud::default();
        let get = |f: usize, i: usize| binary_value(value(f, i), self.fields[f].kind);
        raw.positions = (0..n).map(|i| self.xyz.map(|f| get(f, i))).collect();
        if let Some(normal) = self.normal {
            raw.normals = Some((0..n).map(|i| normal.map(|f| get(f, i) as f32)).collect());
        }
        if let Some(rgb) = self.rgb {
            let bits = |i: usize| {
                let bytes = value(rgb, i);
                u32::from_le_bytes([0, 1, 2, 3].map(|b| bytes.get(b).copied().unwrap_or(0)))
            };
            raw.colors = Some((0..n).map(|i| packed_rgb(bits(i))).collect());
        }
        raw
    }

    fn read_ascii(&self, path: &Path, mut lines: Lines, n: usize) -> Result<RawCloud, ImportError> {
        // Token index of each field's first value on a line.
        let mut token_at = Vec::with_capacity(self.fields.len());
        let mut total = 0;
        for field in self.fields {
            token_at.push(total);
            total += field.count;
        }
        let mut raw = RawCloud::default();
        raw.positions.reserve(n.min(lines_len_hint(&lines)));
        let mut normals = Vec::new();
        let mut colors = Vec::new();
        let mut row = 0;
        while row < n {
            let Some(line) = lines.next_line(path)? else {
                return Err(malformed(
                    path,
                    format!(
                        "file ends at line {} after {row} of {n} points",
                        lines.line_no()
                    ),
                ));
            };
            let line_no = lines.line_no();
            let tokens: Vec<&str> = line.split_ascii_whitespace().collect();
            if tokens.is_empty() {
                continue;
            }
            if tokens.len() < total {
                return Err(malformed(
                    path,
                    format!(
                        "point {row} at line {line_no}: expected {total} values, found {}",
                        tokens.len()
                    ),
                ));
            }
            let get = |f: usize| {
                parse_number::<f64>(path, tokens[token_at[f]], &self.fields[f].name, line_no)
            };
            raw.positions
                .push([get(self.xyz[0])?, get(self.xyz[1])?, get(self.xyz[2])?]);
            if let Some([a, b, c]) = self.normal {
                normals.push([get(a)? as f32, get(b)? as f32, get(c)? as f32]);
            }
            if let Some(f) = self.rgb {
                let v = get(f)?;
                let bits = if self.fields[f].kind == 'F' {
                    (v as f32).to_bits()
                } else {
                    v as u32
                };
                colors.push(packed_rgb(bits));
            }
            row += 1;
        }
        raw.normals = self.normal.map(|_| normals);
        raw.colors = self.rgb.map(|_| colors);
        Ok(raw)
    }
}
