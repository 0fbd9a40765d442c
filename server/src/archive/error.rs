//! Errors of reading and writing `.cas` archives. Every variant names the file and, where one is
//! at fault, the section, so a user can tell a truncated copy from a corrupt one from a file
//! written by another version.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ArchiveError {
    /// The I/O error's text is in the message, not chained as a source: said once.
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: not a .cas archive (first bytes {found:02x?}, expected {expected:02x?})")]
    BadMagic {
        path: PathBuf,
        found: Vec<u8>,
        expected: Vec<u8>,
    },
    #[error("{path}: archive format version {found}; this build reads version {supported} only")]
    UnsupportedVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{path}: archive kind {found} ({name}) is not supported by this build")]
    UnsupportedKind {
        path: PathBuf,
        found: u32,
        name: &'static str,
    },
    #[error("{path}: truncated: the {section} needs {needed} bytes but the file has {len}")]
    Truncated {
        path: PathBuf,
        section: &'static str,
        needed: u64,
        len: u64,
    },
    #[error(
        "{path}: section {section}: checksum mismatch (stored {stored:08x}, computed {computed:08x}); the file is corrupt"
    )]
    Checksum {
        path: PathBuf,
        section: &'static str,
        stored: u32,
        computed: u32,
    },
    #[error("{path}: section {section}: {message}")]
    Malformed {
        path: PathBuf,
        section: &'static str,
        message: String,
    },
    #[error("{path}: required section {section} is missing")]
    MissingSection {
        path: PathBuf,
        section: &'static str,
    },
    #[error("refusing to write {path}: {message}")]
    InvalidContents { path: PathBuf, message: String },
}

impl ArchiveError {
    pub(crate) fn io(path: &std::path::Path, error: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            error,
        }
    }

    pub(crate) fn malformed(
        path: &std::path::Path,
        section: &'static str,
        message: impl Into<String>,
    ) -> Self {
        Self::Malformed {
            path: path.to_path_buf(),
            section,
            message: message.into(),
        }
    }
}
