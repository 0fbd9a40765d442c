//! Helpers shared by the importers: reading a file with a typed error, the `Malformed`
//! constructor, and a line/token cursor over text that remembers 1-based line numbers so every
//! parse error can say where it happened.

use std::path::Path;

use super::ImportError;

/// Builds the error every importer returns for bad input: file name plus what and where.
pub(crate) fn malformed(path: &Path, message: impl Into<String>) -> ImportError {
    ImportError::Malformed {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Reads a whole file; inputs are read at once because every format here needs random access
/// or a full pass anyway, and one read is the fastest way to get the bytes.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, ImportError> {
    std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Iterates over the lines of a byte buffer (LF or CRLF) with their 1-based numbers.
pub(crate) struct Lines<'a> {
    data: &'a [u8],
    pos: usize,
    line_no: usize,
}

impl<'a> Lines<'a> {
    pub(crate) fn new(data: &'a [u8]) -> Self {
        Self {
            data,
            pos: 0,
            line_no: 0,
        }
    }

    /// Lines of `data`, numbered as if `lines_before` lines preceded it (a body after a header).
    pub(crate) fn after(data: &'a [u8], lines_before: usize) -> Self {
        Self {
            data,
            pos: 0,
            line_no: lines_before,
        }
    }

    /// Byte offset just after the last line returned (where binary data would start).
    pub(crate) fn byte_offset(&self) -> usize {
        self.pos
    }

    /// Bytes not yet returned as lines.
    pub(crate) fn remaining_bytes(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    /// Number of the last line returned (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line_no
    }

    /// Next line as text, without its line ending; `None` at the end of the data.
    pub(crate) fn next_line(&mut self, path: &Path) -> Result<Option<&'a str>, ImportError> {
        if self.pos >= self.data.len() {
            return Ok(None);
        }
        let rest = &self.data[self.pos..];
        let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        self.pos += (len + 1).min(rest.len());
        self.line_no += 1;
        let mut line = &rest[..len];
        if let [head @ .., b'\r'] = line {
            line = head;
        }
        std::str::from_utf8(line)
            .map(Some)
            .map_err(|_| malformed(path, format!("line {} is not UTF-8 text", self.line_no)))
    }
}

/// Whitespace-separated tokens across lines, skipping `#` comments when asked (OFF allows
/// records to be split over lines, so a token stream is the honest reading of the format).
pub(crate) struct Tokens<'a> {
    lines: Lines<'a>,
    current: std::str::SplitAsciiWhitespace<'a>,
    strip_comments: bool,
}

impl<'a> Tokens<'a> {
    pub(crate) fn new(lines: Lines<'a>, strip_comments: bool) -> Self {
        Self {
            lines,
            current: "".split_ascii_whitespace(),
            strip_comments,
        }
    }

    pub(crate) fn line_no(&self) -> usize {
        self.lines.line_no()
    }

    /// Next token, or `None` at the end of the data.
    pub(crate) fn next_token(&mut self, path: &Path) -> Result<Option<&'a str>, ImportError> {
        loop {
            if let Some(token) = self.current.next() {
                return Ok(Some(token));
            }
            let Some(mut line) = self.lines.next_line(path)? else {
                return Ok(None);
            };
            if self.strip_comments
                && let Some(hash) = line.find('#')
            {
                line = &line[..hash];
            }
            self.current = line.split_ascii_whitespace();
        }
    }
}

/// Parses one token as a number, or says which field on which line was bad.
pub(crate) fn parse_number<T: std::str::FromStr>(
    path: &Path,
    token: &str,
    what: &str,
    line_no: usize,
) -> Result<T, ImportError> {
    token.parse::<T>().map_err(|_| {
        malformed(
            path,
            format!("expected {what} at line {line_no}, found {token:?}"),
        )
    })
}

/// Parses the first `N` tokens of `fields` as f64, naming the record on failure.
pub(crate) fn parse_f64s<const N: usize>(
    path: &Path,
    fields: &[&str],
    what: &str,
    line_no: usize,
) -> Result<[f64; N], ImportError> {
    if fields.len() < N {
        return Err(malformed(
            path,
            format!(
                "expected {N} numbers ({what}) at line {line_no}, found {}",
                fields.len()
            ),
        ));
    }
    let mut out = [0.0; N];
    for (slot, token) in out.iter_mut().zip(fields) {
        *slot = parse_number(path, token, what, line_no)?;
    }
    Ok(out)
}

/// Converts a colour channel given either as 0..=255 or as a 0..=1 float to 8 bits.
pub(crate) fn unit_to_u8(value: f64) -> u8 {
    (value * 255.0).round().clamp(0.0, 255.0) as u8
}
