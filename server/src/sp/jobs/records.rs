//! Files of fixed-size point records, for the work files too large to build in memory first
//! (partitions, tiles): written by appending, so many can be filled at once while the input
//! streams by, and checked whole when read. Layout: an 8-byte magic, the format version, the
//! records, then their count and the CRC-32 of their bytes. A writer writes under a temporary
//! name and renames when finished, so a file under its final name is complete.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::JobError;
use super::files::WORK_FORMAT_VERSION;

/// One input point on its way through a job build.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointRecord {
    /// Model-local position.
    pub pos: [f32; 3],
    /// Zero where there is none (a zero normal reads as missing, as in the builder).
    pub normal: [f32; 3],
    pub color: [u8; 3],
    /// Index in the input.
    pub index: u32,
    /// Position in the file's intended order (records may be appended in any order).
    pub slot: u32,
}

pub const RECORD_BYTES: usize = 12 + 12 + 3 + 4 + 4;
const HEADER_BYTES: usize = 8 + 4;
const TRAILER_BYTES: usize = 8 + 4;
/// Per-file write buffer: hundreds of files may be open at once.
const WRITE_BUFFER_BYTES: usize = 64 << 10;

impl PointRecord {
    fn to_bytes(self) -> [u8; RECORD_BYTES] {
        let mut out = [0u8; RECORD_BYTES];
        let mut at = 0;
        let mut put = |bytes: &[u8]| {
            out[at..at + bytes.len()].copy_from_slice(bytes);
            at += bytes.len();
        };
        for c in self.pos.iter().chain(&self.normal) {
            put(&c.to_le_bytes());
        }
        put(&self.color);
        put(&self.index.to_le_bytes());
        put(&self.slot.to_le_bytes());
        out
    }

    fn from_bytes(b: &[u8]) -> Self {
        let word = |i: usize| [b[i], b[i + 1], b[i + 2], b[i + 3]];
        let f = |i: usize| f32::from_le_bytes(word(i));
        Self {
            pos: [f(0), f(4), f(8)],
            normal: [f(12), f(16), f(20)],
            color: [b[24], b[25], b[26]],
            index: u32::from_le_bytes(word(27)),
            slot: u32::from_le_bytes(word(31)),
        }
    }
}

/// Appends records to a new file.
pub struct RecordWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: BufWriter<fs::File>,
    crc: crc32fast::Hasher,
    count: u64,
}

impl RecordWriter {
    pub fn create(path: &Path, magic: &[u8; 8]) -> Result<Self, JobError> {
        let tmp = path.with_extension("tmp");
        let file = fs::File::create(&tmp).map_err(|source| JobError::Io {
            path: tmp.clone(),
            source,
        })?;
        let mut writer = Self {
            path: path.to_path_buf(),
            tmp,
            file: BufWriter::with_capacity(WRITE_BUFFER_BYTES, file),
            crc: crc32fast::Hasher::new(),
            count: 0,
        };
        writer.write(magic)?;
        writer.write(&WORK_FORMAT_VERSION.to_le_bytes())?;
        Ok(writer)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), JobError> {
        self.file.write_all(bytes).map_err(|source| JobError::Io {
            path: self.tmp.clone(),
            source,
        })
    }

    pub fn push(&mut self, record: &PointRecord) -> Result<(), JobError> {
        let bytes = record.to_bytes();
        self.crc.update(&bytes);
        self.count += 1;
        self.write(&bytes)
    }

    /// Writes the trailer, syncs and renames the file to its final name.
    pub fn finish(mut self) -> Result<u64, JobError> {
        let count = self.count;
        let crc = self.crc.clone().finalize();
        self.write(&count.to_le_bytes())?;
        self.write(&crc.to_le_bytes())?;
        let io = |path: &Path, source| JobError::Io {
            path: path.to_path_buf(),
            source,
        };
        self.file.flush().map_err(|e| io(&self.tmp, e))?;
        self.file
            .get_ref()
            .sync_all()
            .map_err(|e| io(&self.tmp, e))?;
        fs::rename(&self.tmp, &self.path).map_err(|e| io(&self.path, e))?;
        Ok(count)
    }
}

impl Drop for RecordWriter {
    fn drop(&mut self) {
        // Unfinished: leave nothing behind (after `finish` the temporary name is gone).
        let _ = fs::remove_file(&self.tmp);
    }
}

/// Calls `f` with every record of the file at `path` in order, reading a buffer at a time.
/// The file is checked as it is read (magic, version, length, count, checksum); an error at
/// the end means records already passed to `f` were not good either, so a caller must drop
/// what it made of them.
pub fn for_each_record(
    path: &Path,
    magic: &[u8; 8],
    f: &mut dyn FnMut(PointRecord) -> Result<(), JobError>,
) -> Result<(), JobError> {
    use std::io::Read;
    let io = |source| JobError::Io {
        path: path.to_path_buf(),
        source,
    };
    let corrupt = |why: String| JobError::Corrupt {
        path: path.to_path_buf(),
        why,
    };
    let mut file = fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len() as usize;
    if len < HEADER_BYTES + TRAILER_BYTES
        || !(len - HEADER_BYTES - TRAILER_BYTES).is_multiple_of(RECORD_BYTES)
    {
        return Err(corrupt(format!(
            "{len} bytes is not a whole number of records"
        )));
    }
    let mut header = [0u8; HEADER_BYTES];
    file.read_exact(&mut header).map_err(io)?;
    check_header(&header, magic).map_err(corrupt)?;
    let count = (len - HEADER_BYTES - TRAILER_BYTES) / RECORD_BYTES;
    let mut crc = crc32fast::Hasher::new();
    let mut buffer = vec![0u8; RECORD_BYTES * 8192];
    let mut left = count;
    while left > 0 {
        let take = left.min(8192);
        let bytes = &mut buffer[..take * RECORD_BYTES];
        file.read_exact(bytes).map_err(io)?;
        crc.update(bytes);
        for chunk in bytes.chunks_exact(RECORD_BYTES) {
            f(PointRecord::from_bytes(chunk))?;
        }
        left -= take;
    }
    let mut trailer = [0u8; TRAILER_BYTES];
    file.read_exact(&mut trailer).map_err(io)?;
    check_trailer(&trailer, count, crc.finalize()).map_err(corrupt)
}

fn check_header(header: &[u8], magic: &[u8; 8]) -> Result<(), String> {
    if &header[..8] != magic {
        return Err("not a point record file of a job build".into());
    }
    let version = u32::from_le_bytes([header[8], header[9], header[10], header[11]]);
    if version != WORK_FORMAT_VERSION {
        return Err(format!(
            "written by work format {version}, this build reads {WORK_FORMAT_VERSION}"
        ));
    }
    Ok(())
}

fn check_trailer(trailer: &[u8], records: usize, crc: u32) -> Result<(), String> {
    let mut count = [0u8; 8];
    count.copy_from_slice(&trailer[..8]);
    let count = u64::from_le_bytes(count);
    if count != records as u64 {
        return Err(format!("{records} records where the trailer says {count}"));
    }
    let stored = u32::from_le_bytes([trailer[8], trailer[9], trailer[10], trailer[11]]);
    if stored != crc {
        return Err("checksum mismatch".into());
    }
    Ok(())
}

/// All records of the file at `path`, checked (magic, version, length, count, checksum).
pub fn read_records(path: &Path, magic: &[u8; 8]) -> Result<Vec<PointRecord>, JobError> {
    let bytes = fs::read(path).map_err(|source| JobError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let corrupt = |why: String| JobError::Corrupt {
        path: path.to_path_buf(),
        why,
    };
    if bytes.len() < HEADER_BYTES + TRAILER_BYTES {
        return Err(corrupt("not a point record file of a job build".into()));
    }
    check_header(&bytes[..HEADER_BYTES], magic).map_err(corrupt)?;
    let body = &bytes[HEADER_BYTES..bytes.len() - TRAILER_BYTES];
    if !body.len().is_multiple_of(RECORD_BYTES) {
        return Err(corrupt(format!(
            "{} bytes is not a whole number of records",
            body.len()
        )));
    }
    check_trailer(
        &bytes[bytes.len() - TRAILER_BYTES..],
        body.len() / RECORD_BYTES,
        crc32fast::hash(body),
    )
    .map_err(corrupt)?;
    Ok(body
        .chunks_exact(RECORD_BYTES)
        .map(PointRecord::from_bytes)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_damage_is_caught() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.bin");
        let records: Vec<PointRecord> = (0..1000u32)
            .map(|i| PointRecord {
                pos: [i as f32, -1.5, 3.25],
                normal: [0.0, 0.0, 1.0],
                color: [1, 2, i as u8],
                index: i * 3,
                slot: 999 - i,
            })
            .collect();
        let mut w = RecordWriter::create(&path, b"CASTEST\0").unwrap();
        for r in &records {
            w.push(r).unwrap();
        }
        assert_eq!(w.finish().unwrap(), 1000);
        assert_eq!(read_records(&path, b"CASTEST\0").unwrap(), records);
        let mut streamed = Vec::new();
        for_each_record(&path, b"CASTEST\0", &mut |r| {
            streamed.push(r);
            Ok(())
        })
        .unwrap();
        assert_eq!(streamed, records);
        assert!(read_records(&path, b"CASPART\0").is_err());
        let mut bytes = fs::read(&path).unwrap();
        bytes[100] ^= 1;
        fs::write(&path, &bytes).unwrap();
        let err = read_records(&path, b"CASTEST\0").unwrap_err();
        assert!(err.to_string().contains("checksum"), "{err}");
        let err = for_each_record(&path, b"CASTEST\0", &mut |_| Ok(())).unwrap_err();
        assert!(err.to_string().contains("checksum"), "{err}");
        fs::write(&path, &bytes[..bytes.len() - 40]).unwrap();
        assert!(read_records(&path, b"CASTEST\0").is_err());
    }

    #[test]
    fn an_unfinished_writer_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.bin");
        let mut w = RecordWriter::create(&path, b"CASTEST\0").unwrap();
        w.push(&PointRecord::default()).unwrap();
        drop(w);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
