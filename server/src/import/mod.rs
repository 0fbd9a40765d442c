//! INTERFACE (owned by the import helper; keep these types and `import_paths`).

use std::path::PathBuf;

use thiserror::Error;

/// Points (and optional faces) of one model, in model-local f32 coordinates.
///
/// World coordinates are `offset + position`: the offset (the centre of the input's f64
/// bounding box) is removed while coordinates are still f64, so LIDAR keeps its precision.
#[derive(Clone, Debug, Default)]
pub struct PointCloud {
    pub offset: [f64; 3],
    pub positions: Vec<[f32; 3]>,
    /// Unit normals, one per point: from the file, area-weighted from faces, or kNN PCA.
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
    Io { path: PathBuf, source: std::io::Error },
}
