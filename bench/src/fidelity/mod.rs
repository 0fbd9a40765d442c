//! Image fidelity of each system's frame against the full-resolution input (thesis §6.2.3's
//! image comparison): the reference is the input mesh drawn as its shaded triangles
//! (`mesh`), ours is the converged cut drawn by the viewer's software renderer (the same
//! Sobol points and shading as the GPU path), QSplat's is its cut drawn as QSplat draws it —
//! a square splat of the node sphere's projected diameter, lit from its normal — all with the
//! same camera, window and shading, over black. A point-cloud input (a scan) is drawn as
//! oriented discs instead (`cloud`) and every system unlit; a COPC viewer's frame is its
//! visible chunks' points as squares of Potree's adaptive size ([`render_copc`]).

pub mod cloud;
pub mod mesh;
pub mod metrics;

use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use cas_client::render::settings::Shading;
use cas_client::render::shading::shade;
use cas_client::render::software::{Splat, splat_points};
use cas_client::render::sync::sync_store;
use cas_client::render::{RenderSettings, RenderedImage, SoftwareRenderer};
use cas_client::session::ClientSession;
use cas_protocol::generate::NO_COLOR_GREY;
use cas_protocol::msg::Camera;
use cas_protocol::view::ViewGeometry;
use cas_server::import::{ImportOptions, PointCloud, import_paths};
use glam::{DVec3, Vec3};

pub use metrics::{Fidelity, compare};

use crate::qsplat::QsModel;

/// The full-resolution input, in the model-local frame of an archive built from it: a mesh
/// as its shaded triangles, a point cloud as unlit oriented discs.
pub enum Reference {
    Mesh(PointCloud),
    Cloud(cloud::Discs),
}

/// An 8-bit colour as 0..1 albedo.
fn albedo(c: &[u8; 3]) -> Vec3 {
    Vec3::new(f32::from(c[0]), f32::from(c[1]), f32::from(c[2])) / 255.0
}

impl Reference {
    /// Imports `path` with its normals: a mesh (OBJ, OFF, PLY with faces) or a point cloud.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let cloud = import_paths(&[path.to_path_buf()], &ImportOptions::default())
            .with_context(|| format!("importing {}", path.display()))?;
        anyhow::ensure!(
            !cloud.positions.is_empty(),
            "{} has no points",
            path.display()
        );
        if cloud.faces.as_ref().is_some_and(|f| !f.is_empty()) {
            return Ok(Reference::Mesh(cloud));
        }
        let colors: Vec<Vec3> = cloud
            .colors
            .as_ref()
            .map_or_else(Vec::new, |c| c.iter().map(albedo).collect());
        Ok(Reference::Cloud(cloud::Discs::new(
            &cloud.positions,
            &cloud.normals,
            &colors,
        )))
    }

    /// The settings every system is drawn with against this reference: the viewer's
    /// defaults, unlit for a point cloud.
    pub fn settings(&self) -> RenderSettings {
        let mut s = RenderSettings::default();
        s.shading.lit = matches!(self, Reference::Mesh(_));
        s
    }

    pub fn render(&self, camera: &Camera, viewport_px: [u32; 2]) -> RenderedImage {
        let cloud = match self {
            Reference::Cloud(discs) => return discs.render(camera, viewport_px),
            Reference::Mesh(cloud) => cloud,
        };
        let colors = cloud.colors.as_ref();
        let vertex_albedo = |i: usize| {
            colors
                .and_then(|c| c.get(i))
                .map_or(Vec3::splat(NO_COLOR_GREY), albedo)
        };
        let mesh = mesh::Mesh {
            positions: &cloud.positions,
            normals: &cloud.normals,
            faces: cloud.faces.as_deref().unwrap_or(&[]),
            albedo: &vertex_albedo,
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

/// Our converged cut as the viewer's software renderer draws it (`settings`: the
/// reference's, [`Reference::settings`]).
pub fn render_ours(
    session: &ClientSession,
    camera: &Camera,
    viewport_px: [u32; 2],
    settings: &RenderSettings,
) -> Drawn {
    let mut renderer = SoftwareRenderer::new();
    sync_store(renderer.nodes(), session);
    let start = Instant::now();
    let (image, points) = renderer.render(camera, viewport_px, settings);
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

/// A COPC viewer's frame: the points of `keys` (the chunks it shows) as squares of Potree's
/// adaptive size — the node level's spacing projected at the point's depth, at least 1 px —
/// in their colours, unlit; `offset` is our local frame's origin in world coordinates.
/// Approximate: Potree also scales by a user point size (1 here) and blends nothing.
pub fn render_copc<R: std::io::Read + std::io::Seek>(
    file: &crate::copc::CopcFile,
    decoder: &mut crate::copc::NodeDecoder<'_, R>,
    keys: &[crate::copc::VoxelKey],
    offset: DVec3,
    camera: &Camera,
    viewport_px: [u32; 2],
) -> anyhow::Result<Drawn> {
    let mut chunks = Vec::with_capacity(keys.len());
    for &key in keys {
        chunks.push((key, decoder.read(file, key)?));
    }
    let start = Instant::now();
    let geometry = ViewGeometry::new(camera, viewport_px);
    // 16-bit colours unless every value fits 8 bits, as the importer decides.
    let max = chunks
        .iter()
        .flat_map(|(_, p)| p.iter().filter_map(|p| p.rgb))
        .flatten()
        .max()
        .unwrap_or(0);
    let to_u8 = |v: u16| {
        if max <= 255 {
            v as u8
        } else {
            ((u32::from(v) + 128) / 257) as u8
        }
    };
    let mut splats = Vec::new();
    for (key, points) in &chunks {
        let spacing = file.spacing_at(key.level) as f32;
        for p in points {
            let position = (p.position - offset).as_vec3();
            let z = geometry.depth(position);
            if !(z > geometry.near()) {
                continue;
            }
            let rgb = p.rgb.map_or([NO_COLOR_BYTE; 3], |c| c.map(to_u8));
            splats.push(Splat {
                position,
                rgba: [rgb[0], rgb[1], rgb[2], 255],
                scale: (spacing * geometry.focal_px() / z).max(1.0),
            });
        }
    }
    let image = splat_points(&splats, camera, viewport_px, 1.0, [0, 0, 0, 0], 4);
    Ok(Drawn {
        image,
        points: splats.len() as u64,
        frame_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// [`NO_COLOR_GREY`] as a byte.
const NO_COLOR_BYTE: u8 = (NO_COLOR_GREY * 255.0 + 0.5) as u8;
