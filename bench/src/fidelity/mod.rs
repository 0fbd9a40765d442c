//! Image fidelity of each system's frame against the full-resolution input (thesis §6.2.3's
//! image comparison): the reference is the input mesh drawn as its shaded triangles
//! (`mesh`), ours is the converged cut drawn by the viewer's software renderer (the same
//! Sobol points and shading as the GPU path), QSplat's is its cut drawn as QSplat draws it —
//! a square splat of the node sphere's projected diameter, lit from its normal — all with the
//! same camera, window and shading, over black.

pub mod mesh;
pub mod metrics;

use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use cas_client::app::stream::sync_store;
use cas_client::render::settings::Shading;
use cas_client::render::shading::shade;
use cas_client::render::software::{Splat, splat_points};
use cas_client::render::{RenderSettings, RenderedImage, SoftwareRenderer};
use cas_client::session::ClientSession;
use cas_protocol::generate::NO_COLOR_GREY;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use glam::{DVec3, Vec3};

pub use metrics::{Fidelity, compare};

use crate::qsplat::QsModel;

/// The input mesh, in the model-local frame of an archive built from it.
pub struct Reference {
    cloud: PointCloud,
}

impl Reference {
    /// Imports `path` (a mesh: OBJ, OFF, PLY with faces) with its vertex normals.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let cloud = import_paths(&[path.to_path_buf()], &ImportOptions::default())
            .with_context(|| format!("importing {}", path.display()))?;
        anyhow::ensure!(
            cloud.faces.as_ref().is_some_and(|f| !f.is_empty()),
            "{} has no triangles; the reference renderer draws meshes only",
            path.display()
        );
        Ok(Reference { cloud })
    }

    pub fn render(&self, camera: &Camera, viewport_px: [u32; 2]) -> RenderedImage {
        let colors = self.cloud.colors.as_ref();
        let albedo = |i: usize| {
            colors
                .and_then(|c| c.get(i))
                .map_or(Vec3::splat(NO_COLOR_GREY), |c| {
                    Vec3::new(f32::from(c[0]), f32::from(c[1]), f32::from(c[2])) / 255.0
                })
        };
        let mesh = mesh::Mesh {
            positions: &self.cloud.positions,
            normals: &self.cloud.normals,
            faces: self.cloud.faces.as_deref().unwrap_or(&[]),
            albedo: &albedo,
        };
        mesh::render_mesh(&mesh, camera, viewport_px, &Shading::default())
    }
}

/// One system's frame: the image, how many points or splats it drew, and its time on this
/// machine's cores (ours: point generation, shading and splatting, after the node store is
/// filled; QSplat: shading its drawn nodes and splatting them).
pub struct Drawn {
    pub image: RenderedImage,
    pub points: u64,
    pub frame_ms: f64,
}

/// Our converged cut as the viewer's software renderer draws it (default settings).
pub fn render_ours(session: &ClientSession, camera: &Camera, viewport_px: [u32; 2]) -> Drawn {
    let mut renderer = SoftwareRenderer::new();
    sync_store(renderer.nodes(), session);
    let start = Instant::now();
    let (image, points) = renderer.render(camera, viewport_px, &RenderSettings::default());
    Drawn {
        image,
        points,
        frame_ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// QSplat's drawn nodes (`(node index, projected diameter)`) as squares of that diameter,
/// lit from each node's normal; `offset` takes QSplat's file coordinates to our local frame
/// (local = file − offset).
pub fn render_qsplat(
    model: &QsModel,
    drawn: &[(usize, f32)],
    offset: DVec3,
    camera: &Camera,
    viewport_px: [u32; 2],
) -> Drawn {
    let start = Instant::now();
    let view = ViewGeometry::new(camera, viewport_px).view_from_model();
    let shading = Shading::default();
    let to_u8 = |v: f32| (0.5 + 255.0 * v.clamp(0.0, 1.0)) as u8;
    let splats: Vec<Splat> = drawn
        .iter()
        .filter_map(|&(index, diameter_px)| {
            let node = model.nodes().get(index)?;
            let position = (node.center_vec().as_dvec3() - offset).as_vec3();
            let albedo = node.color.map_or(Vec3::splat(NO_COLOR_GREY), |c| {
                Vec3::new(f32::from(c[0]), f32::from(c[1]), f32::from(c[2])) / 255.0
            });
            let c = shade(albedo, node.normal_vec(), position, &view, &shading);
            Some(Splat {
                position,
                rgba: [to_u8(c.x), to_u8(c.y), to_u8(c.z), 255],
                scale: diameter_px.max(1.0),
            })
        })
        .collect();
    let image = splat_points(&splats, camera, viewport_px, 1.0, [0, 0, 0, 0], 4);
    Drawn {
        image,
        points: splats.len() as u64,
        frame_ms: start.elapsed().as_secs_f64() * 1e3,
    }
}
