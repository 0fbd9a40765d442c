//! Importers: read scans and meshes from PLY, OBJ, OFF, PCD, LAS/LAZ/COPC, XYZ text and
//! Stanford `.conf` alignment files into one [`PointCloud`] with model-local f32 coordinates.
//!
//! Every reader keeps coordinates in f64; [`import_paths`] merges all inputs, removes one
//! common offset (the centre of their f64 bounding box) in f64 and only then converts to f32,
//! so LIDAR keeps its precision. Then normals are completed (see [`crate::normals`]).
//!
//! Bad input never panics: malformed or truncated files give [`ImportError::Malformed`] naming
//! the file, what was expected and where (line, element and row, or byte offset). Points with
//! a NaN or infinite coordinate are dropped and counted ([`ImportReport`]), together with the
//! faces that used them; faces naming a vertex that does not exist are an error.

mod conf;
mod las;
mod laz_check;
mod obj;
mod off;
mod pcd;
mod ply;
mod ply_header;
mod raw;
mod text;
pub mod tiled;
mod xyz;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::normals::{self, NormalReport};

pub use raw::MergeStats;

/// Points (and optional faces) of one model, in model-local f32 coordinates.
///
/// World coordinates are `offset + position`: the offset (the centre of the input's f64
/// bounding box) is removed while coordinates are still f64, so LIDAR keeps its precision.
#[derive(Clone, Debug, Default)]
pub struct PointCloud {
    pub offset: [f64; 3],
    pub positions: Vec<[f32; 3]>,
    /// Unit normals, one per point: from the file, area-weighted from faces, or kNN PCA.
    /// Empty only when normals were not asked for and the input lacked some.
    pub normals: Vec<[f32; 3]>,
    /// 8-bit RGB per point, when the file has colour.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles (indices into `positions`), for mesh inputs.
    pub faces: Option<Vec<[u32; 3]>>,
}

#[derive(Debug, Error)]
pub enum ImportError {
    #[error("{path}: {message}")]
    Malformed { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{path}: unknown file type {extension:?} (expected ply, obj, off, pcd, las, laz, xyz, txt or conf)"
    )]
    UnknownFormat { path: PathBuf, extension: String },
    #[error("no input files given")]
    NoInput,
}

/// Import settings.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Complete missing normals (mesh faces, then kNN PCA). When false, normals are kept only
    /// if every input point has one.
    pub compute_normals: bool,
    /// Neighbours per PCA normal.
    pub k: usize,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            compute_normals: true,
            k: normals::DEFAULT_K,
        }
    }
}

/// What happened during an import besides the cloud itself.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ImportReport {
    pub merge: MergeStats,
    pub normals: NormalReport,
}

/// Input formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Ply,
    Obj,
    Off,
    Pcd,
    /// LAS, LAZ and COPC (`.copc.laz`).
    Las,
    Xyz,
    /// Stanford alignment file listing several scans.
    Conf,
}

impl Format {
    /// Format of a path by its (case-insensitive) extension.
    pub fn from_path(path: &Path) -> Result<Self, ImportError> {
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        Ok(match extension.as_str() {
            "ply" => Self::Ply,
            "obj" => Self::Obj,
            "off" => Self::Off,
            "pcd" => Self::Pcd,
            "las" | "laz" => Self::Las,
            "xyz" | "txt" => Self::Xyz,
            "conf" => Self::Conf,
            _ => {
                return Err(ImportError::UnknownFormat {
                    path: path.to_path_buf(),
                    extension,
                });
            }
        })
    }
}

/// Imports and merges `paths` into one cloud with one common offset, completing normals as
/// `opts` asks.
pub fn import_paths(paths: &[PathBuf], opts: &ImportOptions) -> Result<PointCloud, ImportError> {
    import_paths_with_report(paths, opts).map(|(cloud, _)| cloud)
}

/// [`import_paths`], also saying how many points were dropped and where normals came from.
pub fn import_paths_with_report(
    paths: &[PathBuf],
    opts: &ImportOptions,
) -> Result<(PointCloud, ImportReport), ImportError> {
    let first = paths.first().ok_or(ImportError::NoInput)?;
    let mut raws = Vec::new();
    for path in paths {
        for mut raw in read_any(path)? {
            raw.drop_non_finite();
            raws.push(raw);
        }
    }
    let (mut cloud, segments, merge) = raw::merge(raws, first)?;
    let mut report = ImportReport {
        merge,
        normals: NormalReport::default(),
    };
    if opts.compute_normals {
        report.normals = normals::fill_normals(
            &cloud.positions,
            &mut cloud.normals,
            cloud.faces.as_deref(),
            &segments,
            opts.k,
        );
    } else if cloud.normals.contains(&[0.0; 3]) {
        cloud.normals = Vec::new();
    }
    tracing::debug!(points = cloud.positions.len(), ?report, "imported");
    Ok((cloud, report))
}

/// Reads one file (several raw clouds for a `.conf`).
fn read_any(path: &Path) -> Result<Vec<raw::RawCloud>, ImportError> {
    match Format::from_path(path)? {
        Format::Conf => conf::read(path, &read_single),
        _ => read_single(path).map(|raw| vec![raw]),
    }
}

/// Reads one file that holds a single cloud (a `.conf` may not list another `.conf`).
fn read_single(path: &Path) -> Result<raw::RawCloud, ImportError> {
    let raw = read_format(path)?;
    check_plausible(path, &raw)?;
    Ok(raw)
}

/// Refuses coordinates no scanner or modeller writes: nonzero magnitudes below f32's
/// smallest normal value (1.2e-38). They are what integer bytes give when read as floats,
/// the mark of a header that mis-declares its body (e.g. a PLY vertex count one too high,
/// which reads the first face as a vertex).
fn check_plausible(path: &Path, raw: &raw::RawCloud) -> Result<(), ImportError> {
    let tiny = |c: f64| c != 0.0 && c.abs() < f64::from(f32::MIN_POSITIVE);
    if let Some(index) = raw
        .positions
        .iter()
        .position(|p| p.iter().any(|&c| tiny(c)))
    {
        return Err(text::malformed(
            path,
            format!(
                "point {index} has the coordinates {:?}, below any real value: the header \
                 probably does not describe the data (counts, types or encoding)",
                raw.positions[index]
            ),
        ));
    }
    Ok(())
}

fn read_format(path: &Path) -> Result<raw::RawCloud, ImportError> {
    match Format::from_path(path)? {
        Format::Ply => ply::read(path),
        Format::Obj => obj::read(path),
        Format::Off => off::read(path),
        Format::Pcd => pcd::read(path),
        Format::Las => las::read(path),
        Format::Xyz => xyz::read(path),
        Format::Conf => Err(text::malformed(
            path,
            "a .conf file cannot list another .conf file",
        )),
    }
}
