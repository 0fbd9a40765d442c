//! How codebooks travel (in ModelInfo, the startup phase): one deflated blob. Books whose
//! entries all lie on the log grid (`super::grid`, what the builder writes) are sent as grid
//! codes, each entry's first code as the gap from the entry before and its other codes as
//! the step down from the previous component (entries are descending), so a class costs 2–4
//! bytes before deflate instead of 8 or 12. Any other book is sent as raw f32, so nothing is
//! ever rounded on the way.

use serde::{Deserialize, Serialize};

use super::grid::{grid_code, grid_value};
use super::{Codebooks, MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES};
use crate::varint::{put_varint, read_varint, unzigzag, zigzag};

const RAW: u8 = 0;
const GRID: u8 = 1;
/// Largest inflated blob: three full books of raw f32.
const MAX_BLOB_BYTES: usize =
    16 + 4 * (3 * MAX_SIGMA_P_CLASSES + 2 * MAX_SIGMA_N_CLASSES + 3 * MAX_SIGMA_C_CLASSES);

/// The serialized form of [`Codebooks`].
#[derive(Clone, Serialize, Deserialize)]
pub struct CodebooksWire(Vec<u8>);

fn grid_codes<const D: usize>(book: &[[f32; D]]) -> Option<Vec<[i32; D]>> {
    book.iter()
        .map(|e| {
            let mut k = [0i32; D];
            for (slot, &v) in k.iter_mut().zip(e) {
                *slot = grid_code(v)?;
            }
            Some(k)
        })
        .collect()
}

fn put_grid<const D: usize>(codes: &[[i32; D]], out: &mut Vec<u8>) {
    let mut prev = 0i64;
    for k in codes {
        put_varint(out, zigzag(i64::from(k[0]) - prev));
        prev = i64::from(k[0]);
        for d in 1..D {
            put_varint(out, zigzag(i64::from(k[d - 1]) - i64::from(k[d])));
        }
    }
}

impl From<Codebooks> for CodebooksWire {
    fn from(books: Codebooks) -> Self {
        let mut body = Vec::new();
        for len in [
            books.sigma_p.len(),
            books.sigma_n.len(),
            books.sigma_c.len(),
        ] {
            put_varint(&mut body, len as u64);
        }
        let grids = (
            grid_codes(&books.sigma_p),
            grid_codes(&books.sigma_n),
            grid_codes(&books.sigma_c),
        );
        let format = if let (Some(p), Some(n), Some(c)) = grids {
            put_grid(&p, &mut body);
            put_grid(&n, &mut body);
            put_grid(&c, &mut body);
            GRID
        } else {
            let floats = books.sigma_p.iter().flatten();
            let floats = floats
                .chain(books.sigma_n.iter().flatten())
                .chain(books.sigma_c.iter().flatten());
            for v in floats {
                body.extend_from_slice(&v.to_le_bytes());
            }
            RAW
        };
        let mut out = vec![format];
        out.extend_from_slice(&miniz_oxide::deflate::compress_to_vec(&body, 9));
        CodebooksWire(out)
    }
}

/// A malformed codebook blob.
#[derive(Debug, thiserror::Error)]
pub enum CodebookWireError {
    #[error("codebook blob is empty")]
    Empty,
    #[error("codebook format {0} is not known")]
    UnknownFormat(u8),
    #[error("codebook blob does not inflate")]
    Inflate,
    #[error("codebook blob ends early")]
    Truncated,
    #[error("codebook of {len} entries exceeds the {max} a class field addresses")]
    TooLarge { len: usize, max: usize },
    #[error("codebook grid code leaves the range of f32")]
    OutOfRange,
    #[error("{0} bytes after the codebooks")]
    Trailing(usize),
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn varint(&mut self) -> Result<u64, CodebookWireError> {
        read_varint(self.bytes, &mut self.pos).map_err(|e| match e {
            crate::varint::VarintError::Truncated => CodebookWireError::Truncated,
            crate::varint::VarintError::Overflow => CodebookWireError::OutOfRange,
        })
    }

    fn f32(&mut self) -> Result<f32, CodebookWireError> {
        let end = self.pos + 4;
        let head = self
            .bytes
            .get(self.pos..end)
            .ok_or(CodebookWireError::Truncated)?;
        self.pos = end;
        Ok(f32::from_le_bytes([head[0], head[1], head[2], head[3]]))
    }
}

fn read_book<const D: usize>(
    r: &mut Reader,
    len: usize,
    format: u8,
) -> Result<Vec<[f32; D]>, CodebookWireError> {
    let mut book = Vec::with_capacity(len);
    let mut prev = 0i64;
    for _ in 0..len {
        let mut e = [0f32; D];
        if format == RAW {
            for v in e.iter_mut() {
                *v = r.f32()?;
            }
        } else {
            let mut k = prev + unzigzag(r.varint()?);
            prev = k;
            for (d, v) in e.iter_mut().enumerate() {
                if d > 0 {
                    k -= unzigzag(r.varint()?);
                }
                let code = i32::try_from(k).map_err(|_| CodebookWireError::OutOfRange)?;
                *v = grid_value(code).ok_or(CodebookWireError::OutOfRange)?;
            }
        }
        book.push(e);
    }
    Ok(book)
}

impl TryFrom<CodebooksWire> for Codebooks {
    type Error = CodebookWireError;

    fn try_from(wire: CodebooksWire) -> Result<Self, Self::Error> {
        let (&format, deflated) = wire.0.split_first().ok_or(CodebookWireError::Empty)?;
        if format != RAW && format != GRID {
            return Err(CodebookWireError::UnknownFormat(format));
        }
        let body = miniz_oxide::inflate::decompress_to_vec_with_limit(deflated, MAX_BLOB_BYTES)
            .map_err(|_| CodebookWireError::Inflate)?;
        let mut r = Reader {
            bytes: &body,
            pos: 0,
        };
        let mut lens = [0usize; 3];
        for (slot, max) in lens.iter_mut().zip([
            MAX_SIGMA_P_CLASSES,
            MAX_SIGMA_N_CLASSES,
            MAX_SIGMA_C_CLASSES,
        ]) {
            let len = usize::try_from(r.varint()?).unwrap_or(usize::MAX);
            if len > max {
                return Err(CodebookWireError::TooLarge { len, max });
            }
            *slot = len;
        }
        let books = Codebooks {
            sigma_p: read_book(&mut r, lens[0], format)?,
            sigma_n: read_book(&mut r, lens[1], format)?,
            sigma_c: read_book(&mut r, lens[2], format)?,
        };
        match body.len() - r.pos {
            0 => Ok(books),
            extra => Err(CodebookWireError::Trailing(extra)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::grid::snap;
    use super::*;

    fn books(on_grid: bool) -> Codebooks {
        let v = |x: f32| if on_grid { snap(x) } else { x };
        Codebooks {
            sigma_p: (1..300)
                .map(|i| {
                    let s = 0.1 / i as f32;
                    [v(s), v(s * 0.6), v(s * 0.01)]
                })
                .collect(),
            sigma_n: (1..200)
                .map(|i| [v(1.0 / i as f32), v(0.3 / i as f32)])
                .collect(),
            sigma_c: vec![[v(0.2), v(0.1), v(0.05)]],
        }
    }

    #[test]
    fn grid_and_raw_books_round_trip_exactly() {
        for on_grid in [true, false] {
            let b = books(on_grid);
            let wire = CodebooksWire::from(b.clone());
            assert_eq!(wire.0[0], if on_grid { GRID } else { RAW });
            assert_eq!(Codebooks::try_from(wire).expect("decodes"), b);
        }
        let empty = Codebooks::default();
        assert_eq!(
            Codebooks::try_from(CodebooksWire::from(empty.clone())).expect("empty"),
            empty
        );
    }

    #[test]
    fn grid_books_are_small() {
        let b = books(true);
        let raw_bytes = 4 * (3 * b.sigma_p.len() + 2 * b.sigma_n.len() + 3);
        let wire = CodebooksWire::from(b);
        assert!(
            wire.0.len() * 3 < raw_bytes,
            "{} of {raw_bytes}",
            wire.0.len()
        );
    }

    #[test]
    fn malformed_blobs_are_errors() {
        let good = CodebooksWire::from(books(true)).0;
        assert!(Codebooks::try_from(CodebooksWire(vec![])).is_err());
        assert!(Codebooks::try_from(CodebooksWire(vec![7, 1, 2])).is_err());
        assert!(Codebooks::try_from(CodebooksWire(vec![GRID, 0xff, 0x00])).is_err());
        for cut in 0..good.len() {
            assert!(Codebooks::try_from(CodebooksWire(good[..cut].to_vec())).is_err());
        }
        let huge = {
            let mut body = Vec::new();
            put_varint(&mut body, 5000);
            let mut out = vec![RAW];
            out.extend(miniz_oxide::deflate::compress_to_vec(&body, 6));
            out
        };
        assert!(matches!(
            Codebooks::try_from(CodebooksWire(huge)),
            Err(CodebookWireError::TooLarge { .. })
        ));
        for i in 0..good.len() * 8 {
            let mut bytes = good.clone();
            bytes[i / 8] ^= 1 << (i % 8);
            let _ = Codebooks::try_from(CodebooksWire(bytes));
        }
    }
}
