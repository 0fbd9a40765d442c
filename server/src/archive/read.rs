//! Opening an archive: the frame is checked first (magic, version, kind, length, table
//! checksum, section bounds), then each section the server needs is read and checked against
//! its crc32 and against the others. The point map is only read on request.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use cas_protocol::quant::ModelKind;
use cas_protocol::sp::{SP_COLOR_BYTES, SP_NODE_BYTES};

use super::layout::{
    self, ArchiveKind, FORMAT_VERSION, FileHeader, HEADER_BYTES, MAGIC, MAX_SECTIONS, SectionEntry,
    TABLE_ENTRY_BYTES, section,
};
use super::model_header::ModelHeader;
use super::{Archive, ArchiveError, dp_sections, topology};

/// Reads the byte range of `entry` and checks its crc32.
pub(super) fn read_section(
    file: &mut File,
    path: &Path,
    entry: &SectionEntry,
) -> Result<Vec<u8>, ArchiveError> {
    let io = |e| ArchiveError::io(path, e);
    let len = usize::try_from(entry.length)
        .map_err(|_| ArchiveError::malformed(path, entry.name(), "longer than memory can hold"))?;
    file.seek(SeekFrom::Start(entry.offset)).map_err(io)?;
    let mut bytes = vec![0u8; len];
    file.read_exact(&mut bytes).map_err(io)?;
    check_crc(path, entry, crc32fast::hash(&bytes))?;
    Ok(bytes)
}

fn check_crc(path: &Path, entry: &SectionEntry, computed: u32) -> Result<(), ArchiveError> {
    if computed != entry.crc32 {
        return Err(ArchiveError::Checksum {
            path: path.to_path_buf(),
            section: entry.name(),
            stored: entry.crc32,
            computed,
        });
    }
    Ok(())
}

/// Checks a section's checksum without holding it in memory.
fn check_section_crc(
    file: &mut File,
    path: &Path,
    entry: &SectionEntry,
) -> Result<(), ArchiveError> {
    const CHUNK_BYTES: usize = 1 << 20;
    let io = |e| ArchiveError::io(path, e);
    file.seek(SeekFrom::Start(entry.offset)).map_err(io)?;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0u8; CHUNK_BYTES];
    let mut left = entry.length;
    while left > 0 {
        let n = left.min(CHUNK_BYTES as u64) as usize;
        file.read_exact(&mut buf[..n]).map_err(io)?;
        hasher.update(&buf[..n]);
        left -= n as u64;
    }
    check_crc(path, entry, hasher.finalize())
}

/// Reads and checks the header and section table.
fn read_frame(
    file: &mut File,
    path: &Path,
) -> Result<(Vec<SectionEntry>, u64, ArchiveKind), ArchiveError> {
    let io = |e| ArchiveError::io(path, e);
    let len = file.metadata().map_err(io)?.len();
    let truncated = |section: &'static str, needed: u64| ArchiveError::Truncated {
        path: path.to_path_buf(),
        section,
        needed,
        len,
    };
    let mut head = [0u8; HEADER_BYTES];
    if len < HEADER_BYTES as u64 {
        // Tell a short non-archive from a short archive by whatever magic is there.
        let mut start = vec![0u8; len as usize];
        file.read_exact(&mut start).map_err(io)?;
        // A prefix of the magic, or the magic followed by part of the header.
        let magic_ok = start.starts_with(&MAGIC) || MAGIC.starts_with(&start);
        if !magic_ok || start.is_empty() {
            return Err(bad_magic(path, &start));
        }
        return Err(truncated("header", HEADER_BYTES as u64));
    }
    file.read_exact(&mut head).map_err(io)?;
    if head[0..8] != MAGIC {
        return Err(bad_magic(path, &head[0..8]));
    }
    let header = FileHeader::from_bytes(&head)
        .ok_or_else(|| ArchiveError::malformed(path, "header", "unreadable"))?;
    if header.version != FORMAT_VERSION {
        return Err(ArchiveError::UnsupportedVersion {
            path: path.to_path_buf(),
            found: header.version,
            supported: FORMAT_VERSION,
        });
    }
    if ArchiveKind::from_code(header.kind_code).is_none() {
        return Err(ArchiveError::UnsupportedKind {
            path: path.to_path_buf(),
            found: header.kind_code,
            name: "unknown",
        });
    }
    if header.section_count > MAX_SECTIONS {
        return Err(ArchiveError::malformed(
            path,
            "header",
            format!("{} sections (at most {MAX_SECTIONS})", header.section_count),
        ));
    }
    let table_end = HEADER_BYTES as u64 + header.table_bytes();
    if len < header.file_bytes || len < table_end {
        return Err(truncated("header", header.file_bytes.max(table_end)));
    }
    if len > header.file_bytes {
        return Err(ArchiveError::malformed(
            path,
            "header",
            format!(
                "file is {len} bytes but the header says {}",
                header.file_bytes
            ),
        ));
    }
    let mut table = vec![0u8; header.table_bytes() as usize];
    file.read_exact(&mut table).map_err(io)?;
    let computed = layout::header_crc(&head, &table);
    if computed != header.header_crc {
        return Err(ArchiveError::Checksum {
            path: path.to_path_buf(),
            section: "header and section table",
            stored: header.header_crc,
            computed,
        });
    }
    let mut entries: Vec<SectionEntry> = Vec::with_capacity(header.section_count as usize);
    for raw in table.chunks_exact(TABLE_ENTRY_BYTES) {
        let entry = SectionEntry::from_bytes(raw)
            .ok_or_else(|| ArchiveError::malformed(path, "section table", "unreadable entry"))?;
        let end = entry.offset.checked_add(entry.length);
        if entry.offset < table_end || end.is_none_or(|end| end > len) {
            return Err(ArchiveError::malformed(
                path,
                entry.name(),
                format!(
                    "bytes {}..+{} lie outside the file's data area {table_end}..{len}",
                    entry.offset, entry.length
                ),
            ));
        }
        if entries.iter().any(|e| e.id == entry.id) {
            return Err(ArchiveError::malformed(
                path,
                entry.name(),
                "appears twice in the table",
            ));
        }
        entries.push(entry);
    }
    let kind = ArchiveKind::from_code(header.kind_code).unwrap_or(ArchiveKind::Statistical);
    Ok((entries, len, kind))
}

fn bad_magic(path: &Path, found: &[u8]) -> ArchiveError {
    ArchiveError::BadMagic {
        path: path.to_path_buf(),
        found: found.to_vec(),
        expected: MAGIC.to_vec(),
    }
}

fn find(entries: &[SectionEntry], id: u32, path: &Path) -> Result<SectionEntry, ArchiveError> {
    entries
        .iter()
        .copied()
        .find(|e| e.id == id)
        .ok_or_else(|| ArchiveError::MissingSection {
            path: path.to_path_buf(),
            section: section::name(id),
        })
}

fn u32_section(
    file: &mut File,
    path: &Path,
    entry: &SectionEntry,
    expected: u64,
) -> Result<Vec<u32>, ArchiveError> {
    if entry.length != expected * 4 {
        return Err(ArchiveError::malformed(
            path,
            entry.name(),
            format!(
                "{} bytes, expected {expected} entries of 4 bytes",
                entry.length
            ),
        ));
    }
    let bytes = read_section(file, path, entry)?;
    layout::u32_array(&bytes)
        .ok_or_else(|| ArchiveError::malformed(path, entry.name(), "length is not a multiple of 4"))
}

pub(super) fn open(path: &Path) -> Result<Archive, ArchiveError> {
    let mut file = File::open(path).map_err(|e| ArchiveError::io(path, e))?;
    let (entries, file_bytes, kind) = read_frame(&mut file, path)?;
    let model_entry = find(&entries, section::MODEL_HEADER, path)?;
    let model_bytes = read_section(&mut file, path, &model_entry)?;
    let mut header = ModelHeader::from_bytes(&model_bytes)
        .map_err(|m| ArchiveError::malformed(path, "model header", m))?;
    let malformed = |section, m: String| ArchiveError::malformed(path, section, m);
    let kind_matches = match kind {
        ArchiveKind::Statistical => header.codec.kind == ModelKind::Statistical,
        ArchiveKind::Differential => header.codec.kind == ModelKind::Differential,
    };
    if !kind_matches {
        return Err(malformed(
            "model header",
            format!(
                "codec kind {:?} in a {} archive",
                header.codec.kind,
                kind.name()
            ),
        ));
    }
    let expected_len = match kind {
        ArchiveKind::Differential => 0,
        ArchiveKind::Statistical if header.codec.has_color => SP_NODE_BYTES + SP_COLOR_BYTES,
        ArchiveKind::Statistical => SP_NODE_BYTES,
    };
    if header.record_len as usize != expected_len {
        return Err(malformed(
            "model header",
            format!(
                "record length {} but the codec needs {expected_len}",
                header.record_len
            ),
        ));
    }
    let dp_build = if kind == ArchiveKind::Differential {
        let entry = find(&entries, section::DP_CODEC, path)?;
        let bytes = read_section(&mut file, path, &entry)?;
        let params = dp_sections::codec_params_from_bytes(&bytes)
            .map_err(|m| malformed("DP codec parameters", m))?;
        header.codec.dp = Some(params);
        match entries.iter().find(|e| e.id == section::DP_BUILD) {
            Some(entry) => {
                let bytes = read_section(&mut file, path, entry)?;
                Some(
                    dp_sections::DpBuildSummary::from_bytes(&bytes)
                        .map_err(|m| malformed("DP build summary", m))?,
                )
            }
            None => None,
        }
    } else {
        None
    };
    let nodes = u64::from(header.node_count);
    let first_child = u32_section(
        &mut file,
        path,
        &find(&entries, section::TOPOLOGY, path)?,
        nodes,
    )?;
    let topo = topology::derive(&first_child).map_err(|e| malformed(e.section, e.message))?;
    if topo.leaf_count != header.leaf_count || topo.max_depth != header.max_depth {
        return Err(malformed(
            "topology",
            format!(
                "{} leaves, depth {}; the model header says {} leaves, depth {}",
                topo.leaf_count, topo.max_depth, header.leaf_count, header.max_depth
            ),
        ));
    }
    let counts_entry = find(&entries, section::POINT_COUNTS, path)?;
    let point_count = u32_section(&mut file, path, &counts_entry, nodes)?;
    topology::check_counts(&first_child, &point_count, header.input_points)
        .map_err(|e| malformed(e.section, e.message))?;
    let records_entry = find(&entries, section::NODE_RECORDS, path)?;
    if kind == ArchiveKind::Statistical
        && records_entry.length != nodes * u64::from(header.record_len)
    {
        return Err(malformed(
            "node records",
            format!(
                "{} bytes, expected {nodes} records of {} bytes",
                records_entry.length, header.record_len
            ),
        ));
    }
    let records = read_section(&mut file, path, &records_entry)?;
    let dp = match kind {
        ArchiveKind::Differential => {
            let mut contents =
                dp_sections::decode_records(&header.codec, &records, first_child.len())
                    .map_err(|m| malformed("node records", m))?;
            contents.build = dp_build;
            Some(contents)
        }
        ArchiveKind::Statistical => None,
    };
    let point_map_entry = entries.iter().copied().find(|e| e.id == section::POINT_MAP);
    if let Some(entry) = point_map_entry {
        if entry.length != header.input_points * 4 {
            return Err(malformed(
                "point map",
                format!(
                    "{} bytes for {} input points",
                    entry.length, header.input_points
                ),
            ));
        }
        // Checked here like every other section, but streamed: only `eval` loads it.
        check_section_crc(&mut file, path, &entry)?;
    }
    let up = match entries.iter().find(|e| e.id == section::VIEW_HINTS) {
        Some(entry) => {
            let bytes = read_section(&mut file, path, entry)?;
            let code = layout::u32_array(&bytes)
                .filter(|v| v.len() == 1)
                .map(|v| v[0])
                .ok_or_else(|| {
                    malformed("view hints", format!("{} bytes, expected 4", bytes.len()))
                })?;
            Some(layout::up_from_code(code).ok_or_else(|| {
                malformed(
                    "view hints",
                    format!("up axis code {code}, expected 1 or 2"),
                )
            })?)
        }
        None => None,
    };
    let unified = match entries.iter().find(|e| e.id == section::UNIFIED) {
        Some(entry) if kind == ArchiveKind::Statistical => {
            let bytes = read_section(&mut file, path, entry)?;
            Some(
                super::UnifiedNodes::from_bytes(&bytes, header.codec.has_color, header.node_count)
                    .map_err(|m| malformed("unified correlations", m))?,
            )
        }
        _ => None,
    };
    Ok(Archive {
        path: PathBuf::from(path),
        file_bytes,
        sections: entries,
        header,
        first_child,
        parent: topo.parent,
        node_ids: topo.node_ids,
        point_count,
        records,
        point_map_entry,
        dp,
        up,
        unified,
    })
}
