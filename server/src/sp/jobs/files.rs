//! The files of a job build's work folder. Each is one value: an 8-byte magic naming its
//! kind, a format version, the payload length, the bincode payload and its CRC-32, written
//! to a temporary name and renamed, so a file under its final name is always complete and a
//! job killed mid-write leaves nothing another step would read.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::JobError;

/// Version of every work file's layout; a folder written by another version is refused.
pub const WORK_FORMAT_VERSION: u32 = 1;
const HEADER_BYTES: usize = 8 + 4 + 8;

/// Which value a work file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Plan,
    Split,
    Nodes,
    Order,
}

impl FileKind {
    fn magic(self) -> &'static [u8; 8] {
        match self {
            FileKind::Plan => b"CASPLAN\0",
            FileKind::Split => b"CASSPLT\0",
            FileKind::Nodes => b"CASNODE\0",
            FileKind::Order => b"CASORDR\0",
        }
    }
}

/// A work folder: the plan, one partition per subtree and one split result per finished
/// subtree job.
#[derive(Clone, Debug)]
pub struct WorkDir {
    root: PathBuf,
}

impl WorkDir {
    /// The folder at `root`, created if missing.
    pub fn create(root: &Path) -> Result<Self, JobError> {
        fs::create_dir_all(root).map_err(|source| JobError::Io {
            path: root.to_path_buf(),
            source,
        })?;
        Ok(Self::open(root))
    }

    /// The folder at `root`, as it is.
    pub fn open(root: &Path) -> Self {
        Self {
            root: root.to_path_buf(),
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn plan_path(&self) -> PathBuf {
        self.root.join("plan.bin")
    }

    pub fn partition_path(&self, subtree: usize) -> PathBuf {
        self.root.join(format!("part-{subtree:05}.bin"))
    }

    pub fn split_path(&self, subtree: usize) -> PathBuf {
        self.root.join(format!("split-{subtree:05}.bin"))
    }

    pub fn nodes_path(&self, subtree: usize) -> PathBuf {
        self.root.join(format!("nodes-{subtree:05}.bin"))
    }

    pub fn order_path(&self, subtree: usize) -> PathBuf {
        self.root.join(format!("order-{subtree:05}.bin"))
    }

    /// Removes every work file here (plan, partitions, results, unfinished temporaries) and
    /// nothing else; then the folder itself if that left it empty.
    pub fn clear(&self) -> Result<(), JobError> {
        let io = |source| JobError::Io {
            path: self.root.clone(),
            source,
        };
        let entries = match fs::read_dir(&self.root) {
            Ok(entries) => entries,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(io(e)),
        };
        for entry in entries {
            let entry = entry.map_err(io)?;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let ours = name == "plan.bin"
                || name == "plan.tmp"
                || (["part-", "split-", "nodes-", "order-"]
                    .iter()
                    .any(|p| name.starts_with(p))
                    && (name.ends_with(".bin") || name.ends_with(".tmp")));
            if ours {
                fs::remove_file(entry.path()).map_err(io)?;
            }
        }
        let _ = fs::remove_dir(&self.root);
        Ok(())
    }
}

/// Bytes free for an unprivileged writer on the file system holding `path` (or its nearest
/// existing ancestor); `None` where that cannot be asked.
pub fn free_bytes(path: &Path) -> Option<u64> {
    let mut at = path;
    while !at.exists() {
        at = at.parent()?;
    }
    #[cfg(unix)]
    {
        let stat = rustix::fs::statvfs(at).ok()?;
        Some(stat.f_bavail.saturating_mul(stat.f_frsize))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Writes `value` as a work file of `kind` at `path` (atomically: temporary name, sync,
/// rename).
pub fn write_value<T: Serialize>(path: &Path, kind: FileKind, value: &T) -> Result<(), JobError> {
    let payload =
        bincode::serde::encode_to_vec(value, bincode::config::standard()).map_err(|e| {
            JobError::Corrupt {
                path: path.to_path_buf(),
                why: format!("cannot encode: {e}"),
            }
        })?;
    let mut bytes = Vec::with_capacity(HEADER_BYTES + payload.len() + 4);
    bytes.extend_from_slice(kind.magic());
    bytes.extend_from_slice(&WORK_FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    let io = |source| JobError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = path.with_extension("tmp");
    let result = (|| {
        let mut file = fs::File::create(&tmp)?;
        file.write_all(&bytes)?;
        file.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Reads the work file of `kind` at `path`; `Ok(None)` when there is none.
pub fn read_value<T: DeserializeOwned>(path: &Path, kind: FileKind) -> Result<Option<T>, JobError> {
    let bytes = match fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(JobError::Io {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    let corrupt = |why: String| JobError::Corrupt {
        path: path.to_path_buf(),
        why,
    };
    if bytes.len() < HEADER_BYTES + 4 || &bytes[..8] != kind.magic() {
        return Err(corrupt(format!("not a {kind:?} file of a job build")));
    }
    let word =
        |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let version = word(8);
    if version != WORK_FORMAT_VERSION {
        return Err(corrupt(format!(
            "written by work format {version}, this build reads {WORK_FORMAT_VERSION}"
        )));
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[12..20]);
    let len = u64::from_le_bytes(len);
    if len != (bytes.len() - HEADER_BYTES - 4) as u64 {
        return Err(corrupt(format!(
            "{} bytes where the header says {}",
            bytes.len() - HEADER_BYTES - 4,
            len
        )));
    }
    let payload = &bytes[HEADER_BYTES..bytes.len() - 4];
    if crc32fast::hash(payload) != word(bytes.len() - 4) {
        return Err(corrupt("checksum mismatch".into()));
    }
    let (value, used) = bincode::serde::decode_from_slice(payload, bincode::config::standard())
        .map_err(|e| corrupt(format!("cannot decode: {e}")))?;
    if used != payload.len() {
        return Err(corrupt(format!("{} trailing bytes", payload.len() - used)));
    }
    Ok(Some(value))
}
