//! Shared support of the DP rendering test and the Table 6.2 benchmark: the teapot and bunny
//! as DP sets (built once per process) and as the original surfaces (the bunny's triangles,
//! the teapot's patches tessellated densely from the exact Bezier evaluation), fitted
//! cameras, a small reference triangle rasteriser ([`raster`]) and image measures
//! ([`measure`]: PSNR, the seam statistics of normal/id buffers).
#![allow(dead_code, clippy::unwrap_used)]

pub mod measure;
pub mod raster;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use cas_client::render::orbit::{OrbitCamera, UpAxis};
use cas_protocol::dp::DpNode;
use cas_protocol::msg::Camera;
use cas_server::dp::{DpInput, DpParams, PatchSet, build_dp_set, read_bpt};
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use glam::Vec3;

pub use raster::TriMesh;

/// `../shared/data`, or `None` with a printed note.
pub fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping: {} not found", dir.display());
        None
    }
}

/// A model as DPs (the simplified leaves) plus the surface they were built from.
pub struct DpModel {
    pub name: &'static str,
    pub dps: Vec<DpNode>,
    pub colors: Option<Vec<[u8; 3]>>,
    pub surface: TriMesh,
    pub up: UpAxis,
    /// Bounding box of the surface (model-local).
    pub bbox: (Vec3, Vec3),
}

impl DpModel {
    /// The whole model in view, from the front and a little above.
    pub fn camera(&self) -> Camera {
        OrbitCamera::fit(self.bbox.0, self.bbox.1, self.up).camera()
    }
}

pub fn load_teapot_patches() -> Option<PatchSet> {
    Some(read_bpt(&data_dir()?.join("patches/teapot.bpt")).expect("teapot.bpt parses"))
}

pub fn load_bunny_mesh() -> Option<PointCloud> {
    let path = data_dir()?.join("meshes/bunny.obj");
    let opts = ImportOptions {
        compute_normals: false,
        ..ImportOptions::default()
    };
    Some(import_paths(&[path], &opts).expect("bunny imports"))
}

/// Leaves of the DP set built from `input` with `params`.
pub fn build_leaves(input: DpInput<'_>, params: &DpParams) -> (Vec<DpNode>, Option<Vec<[u8; 3]>>) {
    let set = build_dp_set(input, params).expect("DP build");
    let tree = &set.tree;
    let leaves: Vec<usize> = (0..tree.nodes.len()).filter(|&i| tree.is_leaf(i)).collect();
    let dps = leaves.iter().map(|&i| tree.nodes[i]).collect();
    let colors = tree
        .colors
        .as_ref()
        .map(|c| leaves.iter().map(|&i| c[i]).collect());
    (dps, colors)
}

fn bbox_of(mesh: &TriMesh) -> (Vec3, Vec3) {
    mesh.positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

/// The teapot: DPs from a `samples`² grid per patch (simplified), surface tessellated
/// `tess`² quads per patch.
pub fn teapot(samples: u32, tess: u32) -> Option<DpModel> {
    let set = load_teapot_patches()?;
    let params = DpParams {
        patch_samples: samples,
        ..DpParams::default()
    };
    let (dps, colors) = build_leaves(DpInput::Patches(&set), &params);
    let surface = raster::tessellate_patches(&set, tess);
    Some(DpModel {
        name: "teapot",
        dps,
        colors,
        bbox: bbox_of(&surface),
        surface,
        up: UpAxis::Z,
    })
}

/// The Stanford bunny: DPs at its vertices (simplified), surface its triangles.
pub fn bunny() -> Option<DpModel> {
    let cloud = load_bunny_mesh()?;
    let (dps, colors) = build_leaves(DpInput::Mesh(&cloud), &DpParams::default());
    let surface = raster::mesh_of_cloud(&cloud);
    Some(DpModel {
        name: "bunny",
        dps,
        colors,
        bbox: bbox_of(&surface),
        surface,
        up: UpAxis::Y,
    })
}

/// [`teapot`] (40² samples per patch, 48² tessellation) built once per process.
pub fn shared_teapot() -> Option<&'static DpModel> {
    static MODEL: OnceLock<Option<DpModel>> = OnceLock::new();
    MODEL.get_or_init(|| teapot(40, 48)).as_ref()
}

/// [`bunny`] built once per process.
pub fn shared_bunny() -> Option<&'static DpModel> {
    static MODEL: OnceLock<Option<DpModel>> = OnceLock::new();
    MODEL.get_or_init(bunny).as_ref()
}

/// Writes an image for inspection under target/render-tests (best effort).
pub fn keep(image: &cas_client::render::RenderedImage, name: &str) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/render-tests");
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = image.save_png(&dir.join(name));
    }
}
