//! Opening a COPC file: the LAS 1.4 header, the VLRs (COPC info, laszip) and the EVLR headers
//! ([`super::header`]), then the hierarchy pages ([`super::hierarchy`]), each read with one
//! seek and one exact read, as a viewer's ranged requests would; the point data is never read
//! here.
//!
//! The local frame. Our cameras are f32 and model-local, and COPC coordinates are often
//! georeferenced (lone-star sits at x ≈ 515,000 m), so f32 world coordinates would lose
//! centimetres. The local frame is world minus [`CopcFile::local_offset`], the COPC cube
//! centre, in f64 before the cast; [`CopcFile::local_center`] and [`CopcFile::local_radius`]
//! place cameras around the data's own bounding box (the header's, which can be smaller than
//! the cube).

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};

use super::error::CopcError;
use super::header::{self, CopcInfo, LAS14_HEADER_BYTES, LasHeader};
use super::hierarchy::{Bounds, Hierarchy};
use super::key::VoxelKey;

/// A node's cube in the local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeCube {
    pub center: Vec3,
    pub half_side: f32,
}

impl NodeCube {
    /// Radius of the circumsphere, half the cube's space diagonal.
    pub fn radius(&self) -> f32 {
        self.half_side * 3f32.sqrt()
    }
}

/// A parsed COPC file: everything but the point data.
#[derive(Clone, Debug)]
pub struct CopcFile {
    path: Option<PathBuf>,
    file_len: u64,
    header: LasHeader,
    info: CopcInfo,
    hierarchy: Hierarchy,
}

impl CopcFile {
    /// Opens and parses `path`; keeps the path so [`CopcFile::read_node_points`] can decode.
    pub fn open(path: impl AsRef<Path>) -> Result<CopcFile, CopcError> {
        let path = path.as_ref();
        let mut file = CopcFile::parse_from(BufReader::new(File::open(path)?))?;
        file.path = Some(path.to_path_buf());
        Ok(file)
    }

    /// Parses from any seekable reader (a `Cursor` in tests).
    pub fn parse_from<R: Read + Seek>(mut reader: R) -> Result<CopcFile, CopcError> {
        let file_len = reader.seek(SeekFrom::End(0))?;
        let raw = read_at(
            &mut reader,
            0,
            u64::from(LAS14_HEADER_BYTES),
            "LAS header",
            file_len,
        )?;
        let header = header::parse_header(&raw, file_len)?;
        let info = header::read_vlrs(&mut reader, &header, file_len)?;
        let hierarchy_data = header::find_hierarchy_evlr(&mut reader, &header, file_len)?;
        let point_data_end = if header.evlr_count > 0 {
            header.evlr_offset
        } else {
            file_len
        };
        let bounds = Bounds {
            hierarchy: hierarchy_data,
            point_data: u64::from(header.offset_to_point_data)..point_data_end,
            file_len,
        };
        let hierarchy = Hierarchy::read(
            &mut reader,
            info.root_hier_offset,
            info.root_hier_size,
            &bounds,
        )?;
        if hierarchy.total_points() != header.point_count {
            return Err(CopcError::PointCountMismatch {
                hierarchy: hierarchy.total_points(),
                header: header.point_count,
            });
        }
        Ok(CopcFile {
            path: None,
            file_len,
            header,
            info,
            hierarchy,
        })
    }

    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    pub fn header(&self) -> &LasHeader {
        &self.header
    }

    pub fn info(&self) -> &CopcInfo {
        &self.info
    }

    pub fn hierarchy(&self) -> &Hierarchy {
        &self.hierarchy
    }

    /// Bytes before the point data (LAS header and every VLR): the first request of a viewer,
    /// which needs the COPC info and the laszip VLR before anything else.
    pub fn header_bytes(&self) -> u64 {
        u64::from(self.header.offset_to_point_data)
    }

    /// World position of the local frame's origin: the COPC cube centre.
    pub fn local_offset(&self) -> DVec3 {
        self.info.center
    }

    pub fn to_local(&self, world: DVec3) -> Vec3 {
        (world - self.info.center).as_vec3()
    }

    /// Centre of the header's bounding box, local frame.
    pub fn local_center(&self) -> Vec3 {
        self.to_local((self.header.min + self.header.max) * 0.5)
    }

    /// Half the diagonal of the header's bounding box (m).
    pub fn local_radius(&self) -> f32 {
        ((self.header.max - self.header.min).length() * 0.5) as f32
    }

    /// Point spacing of a level: the root's, halved per level.
    pub fn spacing_at(&self, level: i32) -> f64 {
        self.info.spacing / 2f64.powi(level)
    }

    /// The voxel's cube, local frame (the root cube is centred on the origin).
    pub fn node_cube(&self, key: VoxelKey) -> NodeCube {
        let side_m = 2.0 * self.info.halfsize / 2f64.powi(key.level);
        let corner = |c: i32| -self.info.halfsize + side_m * (f64::from(c) + 0.5);
        NodeCube {
            center: DVec3::new(corner(key.x), corner(key.y), corner(key.z)).as_vec3(),
            half_side: (side_m * 0.5) as f32,
        }
    }
}

/// Reads `len` bytes at `offset`, refusing a range past the end of the file before
/// allocating, so a corrupt size cannot ask for gigabytes.
pub(crate) fn read_at<R: Read + Seek>(
    reader: &mut R,
    offset: u64,
    len: u64,
    what: &'static str,
    file_len: u64,
) -> Result<Vec<u8>, CopcError> {
    let truncated = CopcError::Truncated {
        what,
        offset,
        len,
        file_len,
    };
    match offset.checked_add(len) {
        Some(end) if end <= file_len => {}
        _ => return Err(truncated),
    }
    let Ok(len_usize) = usize::try_from(len) else {
        return Err(truncated);
    };
    let mut buf = vec![0; len_usize];
    reader.seek(SeekFrom::Start(offset))?;
    match reader.read_exact(&mut buf) {
        Ok(()) => Ok(buf),
        Err(e) if e.kind() == ErrorKind::UnexpectedEof => Err(truncated),
        Err(e) => Err(e.into()),
    }
}

/// `N` bytes of `buf` at `at`. Callers pass buffers whose length they have checked, so the
/// zero fallback (instead of a panic) is never what a valid read sees.
pub(crate) fn array_at<const N: usize>(buf: &[u8], at: usize) -> [u8; N] {
    let mut out = [0; N];
    if let Some(src) = at.checked_add(N).and_then(|end| buf.get(at..end)) {
        out.copy_from_slice(src);
    }
    out
}
