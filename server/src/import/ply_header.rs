//! PLY header: the format line, elements with their counts and (scalar or list) properties.
//! Kept apart from the body reader so the grammar of the header is in one place.

use std::path::Path;

use super::ImportError;
use super::text::{Lines, malformed};

/// A PLY scalar type (both the old `uchar` names and the sized `uint8` names).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    pub(crate) fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    pub(crate) fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PropertyKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Clone, Debug)]
pub(crate) struct Property {
    pub name: String,
    pub kind: PropertyKind,
}

#[derive(Clone, Debug)]
pub(crate) struct Element {
    pub name: String,
    pub count: usize,
    pub properties: Vec<Property>,
}

impl Element {
    /// Row size in bytes when every property is a scalar (binary fast path), else `None`.
    pub(crate) fn fixed_row_bytes(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                PropertyKind::Scalar(s) => Some(s.size()),
                PropertyKind::List { .. } => None,
            })
            .sum()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Encoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

#[derive(Clone, Debug)]
pub(crate) struct Header {
    pub encoding: Encoding,
    pub elements: Vec<Element>,
    /// Byte offset of the first body byte (just after the `end_header` line).
    pub body_offset: usize,
    /// Number of header lines, so ASCII body errors can give file line numbers.
    pub header_lines: usize,
}

/// Parses the header from the start of `data`.
pub(crate) fn parse_header(path: &Path, data: &[u8]) -> Result<Header, ImportError> {
    let mut lines = Lines::new(data);
    let first = lines.next_line(path).ok().flatten().unwrap_or("");
    if first.trim_end() != "ply" {
        return Err(malformed(
            path,
            "expected \"ply\" on line 1 (not a PLY file)",
        ));
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(line) = lines.next_line(path)? else {
            return Err(malformed(path, "header ends without \"end_header\""));
        };
        let line_no = lines.line_no();
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        match words.as_slice() {
            ["end_header"] => break,
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLittleEndian,
                    "binary_big_endian" => Encoding::BinaryBigEndian,
                    other => {
                        return Err(malformed(
                            path,
                            format!("unknown PLY format {other:?} at line {line_no}"),
                        ));
                    }
                });
            }
            ["element", name, count] => {
                let count = count.parse::<usize>().map_err(|_| {
                    malformed(
                        path,
                        format!("bad element count {count:?} at line {line_no}"),
                    )
                })?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", rest @ ..] => {
                let Some(element) = elements.last_mut() else {
                    return Err(malformed(
                        path,
                        format!("property before any element at line {line_no}"),
                    ));
                };
                element
                    .properties
                    .push(parse_property(path, rest, line_no)?);
            }
            _ => {
                return Err(malformed(
                    path,
                    format!("unexpected header line {line:?} at line {line_no}"),
                ));
            }
        }
    }
    let Some(encoding) = encoding else {
        return Err(malformed(path, "header has no \"format\" line"));
    };
    Ok(Header {
        encoding,
        elements,
        body_offset: lines.byte_offset(),
        header_lines: lines.line_no(),
    })
}

fn parse_property(path: &Path, words: &[&str], line_no: usize) -> Result<Property, ImportError> {
    let scalar = |name: &str| {
        Scalar::parse(name).ok_or_else(|| {
            malformed(
                path,
                format!("unknown property type {name:?} at line {line_no}"),
            )
        })
    };
    match words {
        ["list", count, item, name] => Ok(Property {
            name: name.to_string(),
            kind: PropertyKind::List {
                count: scalar(count)?,
                item: scalar(item)?,
            },
        }),
        [ty, name] => Ok(Property {
            name: name.to_string(),
            kind: PropertyKind::Scalar(scalar(ty)?),
        }),
        _ => Err(malformed(
            path,
            format!("expected \"property TYPE NAME\" at line {line_no}"),
        )),
    }
}
