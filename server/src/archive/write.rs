//! Writing an archive: the contents are validated with the same checks the reader applies, then
//! written to a temporary file in the destination directory and renamed into place, so a build
//! that is interrupted or fails leaves either the old file or none, never a partial archive.
//! A temporary file that a killed write left behind is removed by the next write into the same
//! directory (`super::stale`).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

use cas_protocol::ModelCodec;
use cas_protocol::codebook::{MAX_SIGMA_C_CLASSES, MAX_SIGMA_N_CLASSES, MAX_SIGMA_P_CLASSES};
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::{SP_COLOR_BYTES, SP_NODE_BYTES};

use super::ArchiveError;
use super::dp_sections::{self, DpBuildSummary};
use super::layout::{
    self, ArchiveKind, FORMAT_VERSION, FileHeader, HEADER_BYTES, SectionEntry, TABLE_ENTRY_BYTES,
    section,
};
use super::model_header::ModelHeader;
use super::stale;
use super::topology;
use crate::sp::SpTree;

/// Everything an archive stores, in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct ArchiveParts {
    pub codec: ModelCodec,
    /// Points of the input (= the root's point count).
    pub input_points: u64,
    /// Leaf size the builder used (informational).
    pub leaf_size: u32,
    /// Per node in breadth-first order: index of the first child, 0 for a leaf.
    pub first_child: Vec<u32>,
    /// Per node: input points it represents.
    pub point_count: Vec<u32>,
    /// `record_len` bytes per node, as the node codec wrote them (statistical), or one
    /// colour-grouped block of every node's record (differential, `record_len` 0).
    pub records: Vec<u8>,
    pub record_len: usize,
    /// Differential archives: the build summary `inspect` reports.
    pub dp_build: Option<DpBuildSummary>,
    /// The up axis the input format implies, for clients' first camera.
    pub up: Option<cas_protocol::msg::UpAxisHint>,
    /// Statistical archives: the unified nodes (`None` or empty: all separate).
    pub unified: Option<super::UnifiedNodes>,
    /// Input point index per slot, node `i` owning the slots from its derived start
    /// (see [`topology::point_starts`]); `None` leaves the section out.
    pub point_map: Option<Vec<u32>>,
}

impl ArchiveParts {
    /// Gathers a built tree and its encoded records. The point map is rearranged into the
    /// archive's derived layout, so it does not depend on how the builder ordered its points.
    pub fn from_sp_tree(
        tree: &SpTree,
        codec: ModelCodec,
        records: Vec<u8>,
        leaf_size: u32,
        with_point_map: bool,
    ) -> Self {
        let record_len = if codec.has_color {
            SP_NODE_BYTES + SP_COLOR_BYTES
        } else {
            SP_NODE_BYTES
        };
        let input_points = tree.point_count.first().copied().map_or(0, u64::from);
        let point_map = with_point_map.then(|| {
            let starts = topology::point_starts(&tree.first_child, &tree.point_count);
            let mut map = vec![0u32; tree.point_order.len()];
            for (i, &fc) in tree.first_child.iter().enumerate() {
                if fc != 0 {
                    continue;
                }
                let (from, to) = (tree.point_start[i] as usize, starts[i] as usize);
                let count = tree.point_count[i] as usize;
                if let (Some(src), Some(dst)) = (
                    tree.point_order.get(from..from + count),
                    map.get_mut(to..to + count),
                ) {
                    dst.copy_from_slice(src);
                }
            }
            map
        });
        Self {
            codec,
            input_points,
            leaf_size,
            first_child: tree.first_child.clone(),
            point_count: tree.point_count.clone(),
            records,
            record_len,
            point_map,
            dp_build: None,
            up: None,
            unified: None,
        }
    }

    /// Runs the reader's checks, so no archive is written that could not be opened.
    fn validate(&self, path: &Path) -> Result<topology::Topology, ArchiveError> {
        let invalid = |message: String| ArchiveError::InvalidContents {
            path: path.to_path_buf(),
            message,
        };
        let expected_len = match self.codec.kind {
            ModelKind::Differential => 0,
            ModelKind::Statistical if self.codec.has_color => SP_NODE_BYTES + SP_COLOR_BYTES,
            ModelKind::Statistical => SP_NODE_BYTES,
        };
        if self.record_len != expected_len {
            return Err(invalid(format!(
                "record length {} does not match the codec ({expected_len} bytes)",
                self.record_len
            )));
        }
        let books = &self.codec.codebooks;
        if books.sigma_p.len() > MAX_SIGMA_P_CLASSES
            || books.sigma_n.len() > MAX_SIGMA_N_CLASSES
            || books.sigma_c.len() > MAX_SIGMA_C_CLASSES
        {
            return Err(invalid(
                "a codebook is larger than its class field can address".into(),
            ));
        }
        let topo = topology::derive(&self.first_child)
            .map_err(|e| invalid(format!("{}: {}", e.section, e.message)))?;
        topology::check_counts(&self.first_child, &self.point_count, self.input_points)
            .map_err(|e| invalid(format!("{}: {}", e.section, e.message)))?;
        match self.codec.kind {
            ModelKind::Differential => {
                dp_sections::decode_records(&self.codec, &self.records, self.first_child.len())
                    .map_err(|m| invalid(format!("node records: {m}")))?;
            }
            ModelKind::Statistical => {
                if self.records.len() != self.record_len * self.first_child.len() {
                    return Err(invalid(format!(
                        "{} record bytes for {} nodes of {} bytes",
                        self.records.len(),
                        self.first_child.len(),
                        self.record_len
                    )));
                }
            }
        }
        if let Some(map) = &self.point_map {
            if map.len() as u64 != self.input_points {
                return Err(invalid(format!(
                    "point map has {} entries for {} input points",
                    map.len(),
                    self.input_points
                )));
            }
            topology::check_permutation(map).map_err(|m| invalid(format!("point map: {m}")))?;
        }
        if let Some(unified) = &self.unified {
            let nodes = self.first_child.len() as u32;
            if let Some((n, _)) = unified.iter().find(|&(n, _)| n >= nodes) {
                return Err(invalid(format!(
                    "unified correlations for node {n} of a {nodes}-node tree"
                )));
            }
        }
        Ok(topo)
    }
}

/// Writes `parts` to `path` atomically; returns the archive's size in bytes.
pub fn write_archive(path: &Path, parts: &ArchiveParts) -> Result<u64, ArchiveError> {
    let topo = parts.validate(path)?;
    let header = ModelHeader {
        input_points: parts.input_points,
        node_count: parts.first_child.len() as u32,
        leaf_count: topo.leaf_count,
        max_depth: topo.max_depth,
        record_len: parts.record_len as u32,
        leaf_size: parts.leaf_size,
        codec: parts.codec.clone(),
    };
    let header_bytes = header.to_bytes();
    // The reader's checks of every value clients will be sent.
    ModelHeader::from_bytes(&header_bytes).map_err(|message| ArchiveError::InvalidContents {
        path: path.to_path_buf(),
        message: format!("model header: {message}"),
    })?;
    let mut sections: Vec<(u32, SectionData)> = vec![
        (section::MODEL_HEADER, SectionData::Bytes(&header_bytes)),
        (section::TOPOLOGY, SectionData::U32s(&parts.first_child)),
        (section::POINT_COUNTS, SectionData::U32s(&parts.point_count)),
        (section::NODE_RECORDS, SectionData::Bytes(&parts.records)),
    ];
    if let Some(map) = &parts.point_map {
        sections.push((section::POINT_MAP, SectionData::U32s(map)));
    }
    let up = parts.up.map(layout::up_code);
    if let Some(code) = &up {
        sections.push((
            section::VIEW_HINTS,
            SectionData::U32s(std::slice::from_ref(code)),
        ));
    }
    let unified = parts
        .unified
        .as_ref()
        .filter(|u| !u.is_empty() && parts.codec.kind == ModelKind::Statistical)
        .map(|u| u.to_bytes(parts.codec.has_color));
    if let Some(bytes) = &unified {
        sections.push((section::UNIFIED, SectionData::Bytes(bytes)));
    }
    let dp_codec = parts.codec.dp.map(|p| p.to_bytes());
    let dp_build = parts.dp_build.map(|b| b.to_bytes());
    let kind = match parts.codec.kind {
        ModelKind::Statistical => ArchiveKind::Statistical,
        ModelKind::Differential => ArchiveKind::Differential,
    };
    if kind == ArchiveKind::Differential {
        if let Some(bytes) = &dp_codec {
            sections.push((section::DP_CODEC, SectionData::Bytes(bytes)));
        }
        if let Some(bytes) = &dp_build {
            sections.push((section::DP_BUILD, SectionData::Bytes(bytes)));
        }
    }

    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let io = |e| ArchiveError::io(path, e);
    stale::remove_abandoned_temps(dir);
    let tmp = tempfile::Builder::new()
        .prefix(stale::TEMP_PREFIX)
        .tempfile_in(dir)
        .map_err(io)?;
    // Held until the rename, so that another write's clean-up leaves this file alone.
    stale::hold(tmp.as_file(), tmp.path());
    let mut out = BufWriter::with_capacity(1 << 20, tmp.as_file());

    // The header and table go in last, once the checksums are known.
    let table_end = (HEADER_BYTES + sections.len() * TABLE_ENTRY_BYTES) as u64;
    out.write_all(&vec![0u8; table_end as usize]).map_err(io)?;
    let mut pos = table_end;
    let mut entries = Vec::with_capacity(sections.len());
    for (id, data) in &sections {
        let start = layout::align_up(pos);
        out.write_all(&vec![0u8; (start - pos) as usize])
            .map_err(io)?;
        let (length, crc32) = data.write(&mut out).map_err(io)?;
        entries.push(SectionEntry {
            id: *id,
            crc32,
            offset: start,
            length,
        });
        pos = start + length;
    }
    let table: Vec<u8> = entries.iter().flat_map(|e| e.to_bytes()).collect();
    let mut file_header = FileHeader {
        version: FORMAT_VERSION,
        kind_code: kind.code(),
        section_count: entries.len() as u32,
        header_crc: 0,
        file_bytes: pos,
    };
    file_header.header_crc = layout::header_crc(&file_header.to_bytes(), &table);
    out.seek(SeekFrom::Start(0)).map_err(io)?;
    out.write_all(&file_header.to_bytes()).map_err(io)?;
    out.write_all(&table).map_err(io)?;
    out.flush().map_err(io)?;
    drop(out);
    tmp.as_file().sync_all().map_err(io)?;
    set_readable(tmp.as_file(), path)?;
    tmp.persist(path)
        .map_err(|e| ArchiveError::io(path, e.error))?;
    Ok(pos)
}

/// Temporary files are created owner-only; an archive is meant to be served, so open it up.
#[cfg(unix)]
fn set_readable(file: &File, path: &Path) -> Result<(), ArchiveError> {
    use std::os::unix::fs::PermissionsExt;
    file.set_permissions(std::fs::Permissions::from_mode(0o644))
        .map_err(|e| ArchiveError::io(path, e))
}

#[cfg(not(unix))]
fn set_readable(_file: &File, _path: &Path) -> Result<(), ArchiveError> {
    Ok(())
}

/// A section's payload, written little-endian while its checksum is computed.
enum SectionData<'a> {
    Bytes(&'a [u8]),
    U32s(&'a [u32]),
}

impl SectionData<'_> {
    fn write(&self, out: &mut impl Write) -> std::io::Result<(u64, u32)> {
        let mut hasher = crc32fast::Hasher::new();
        let mut length = 0u64;
        match self {
            Self::Bytes(bytes) => {
                hasher.update(bytes);
                out.write_all(bytes)?;
                length += bytes.len() as u64;
            }
            Self::U32s(values) => {
                let mut buf = Vec::with_capacity(64 * 1024);
                for chunk in values.chunks(16 * 1024) {
                    buf.clear();
                    buf.extend(chunk.iter().flat_map(|v| v.to_le_bytes()));
                    hasher.update(&buf);
                    out.write_all(&buf)?;
                    length += buf.len() as u64;
                }
            }
        }
        Ok((length, hasher.finalize()))
    }
}
