//! Statistical-point shadows (thesis ch. 7) against ground truth: the input mesh ray cast with
//! exact shadow rays (a BVH), per pixel of the same camera and light.
//!
//! Each pixel the mesh covers gets the truth from the mesh — hard: the segment from the hit
//! point to the light's centre is blocked or not; soft: the share of the light's sample points
//! (the same Fibonacci set as ours) that are visible — and ours from the visibility the
//! server computed for the leaf cut, of the leaf whose mean is nearest the hit point (the node
//! whose generated points a renderer would draw there; an approximation of drawing them, which
//! is what the pixel would show). Agreement = the share of covered pixels where ours and the
//! truth agree on shadowed (visibility < ½); soft = the mean absolute difference.

pub mod bvh;
mod truth;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context;
use cas_server::archive::Archive;
use cas_server::cli::shadows::LightArgs;
use cas_server::eval::nearest::PointIndex;
use cas_server::shadow::{
    self, Light, OccluderTree, QueryCut, ShadowMap, ShadowMode, ShadowParams, sphere_samples,
};
use clap::Args;
use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::fidelity::Reference;
use crate::ours::OursModel;
use bvh::MeshBvh;
pub use truth::default_light;
use truth::{Sample, Scene, ground_truth};

/// Arguments of `cas-bench shadows`.
#[derive(Args, Clone, Debug)]
pub struct ShadowArgs {
    /// Statistical point archive built from `--mesh`.
    #[arg(long)]
    pub archive: PathBuf,
    /// The input mesh (OBJ, OFF, PLY with faces).
    #[arg(long)]
    pub mesh: PathBuf,
    #[command(flatten)]
    pub light: LightArgs,
    /// Image size, WxH.
    #[arg(long, default_value = "512x512")]
    pub size: String,
    /// Eye distance in bounding radii (straight on, as the report's views).
    #[arg(long, default_value_t = 3.0)]
    pub distance: f32,
    /// Also compare soft shadows (the light needs a radius; the default light has one).
    #[arg(long)]
    pub soft: bool,
    /// The thesis' settings exactly (see `cas-server shadows --thesis`).
    #[arg(long)]
    pub thesis: bool,
    /// Shadow query points facing away from the light without a test (see `cas-server
    /// shadows --cull-back-faces`).
    #[arg(long)]
    pub cull_back_faces: bool,
    /// The shadow bias, in σ_p¹ (see `cas-server shadows --query-offset`).
    #[arg(long)]
    pub query_offset: Option<f32>,
    /// Write truth | ours | disagreement as PNGs into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What one comparison measured.
#[derive(Clone, Debug, Serialize)]
pub struct ShadowComparison {
    pub model: String,
    pub size: [u32; 2],
    pub covered_px: u64,
    pub queries: usize,
    pub truth_shadowed: f64,
    pub ours_shadowed: f64,
    /// Share of covered pixels where ours and the truth agree on hard shadow.
    pub hard_agreement: f64,
    /// The best any one-value-per-leaf answer could do: every leaf taking the majority truth
    /// of its pixels (the leaf cut's resolution limit, not the shadow test's).
    pub hard_agreement_leaf_bound: f64,
    /// The same with the builder's unquantized node statistics instead of the decoded ones.
    pub hard_agreement_unquantized: Option<f64>,
    pub hard_seconds: f64,
    pub soft_mean_abs_difference: Option<f64>,
    /// The best one value per leaf could do: every leaf taking the mean truth of its pixels.
    pub soft_leaf_bound: Option<f64>,
    pub soft_seconds: Option<f64>,
}

/// The leaf nearest each covered pixel's point (its slot in the leaf cut).
fn leaf_per_pixel(truth: &[Option<Sample>], index: &PointIndex) -> Vec<Option<usize>> {
    truth
        .par_iter()
        .map(|s| Some(index.nearest(&s.as_ref()?.point.to_array())?.0))
        .collect()
}

/// The visibility `map` gives each covered pixel's leaf.
fn ours_per_pixel(leaf_of: &[Option<usize>], map: &ShadowMap) -> Vec<Option<f32>> {
    leaf_of
        .iter()
        .map(|k| map.visibility.get((*k)?).copied())
        .collect()
}

pub struct Images {
    pub size: [u32; 2],
    /// Shaded grey, RGBA8: truth, ours, and disagreement (red: we shadow a lit pixel; blue:
    /// we light a shadowed one).
    pub truth: Vec<u8>,
    pub ours: Vec<u8>,
    pub disagreement: Vec<u8>,
}

/// Runs the comparison.
pub fn compare(
    archive_path: &Path,
    mesh_path: &Path,
    light: Option<Light>,
    size: [u32; 2],
    distance_radii: f32,
    soft: bool,
    params: &ShadowParams,
) -> anyhow::Result<(ShadowComparison, Images)> {
    let model = OursModel::open(archive_path)?;
    let camera = crate::sweep::camera_at(model.info(), distance_radii);
    let light = light
        .unwrap_or_else(|| default_light(&camera))
        .validated()?;
    let Reference::Mesh(mesh) = Reference::open(mesh_path)? else {
        anyhow::bail!(
            "{} has no faces: the ground truth needs a mesh",
            mesh_path.display()
        );
    };
    let faces = mesh.faces.as_deref().unwrap_or(&[]);
    let archive = Archive::open(archive_path)?;
    let tree = OccluderTree::from_archive(&archive)?;
    let leaves = shadow::query_cut(&tree, QueryCut::Leaves)?;
    let never = AtomicBool::new(false);

    let started = Instant::now();
    let hard = shadow::compute(&tree, &light, params, ShadowMode::Hard, &leaves, &never)?;
    let hard_seconds = started.elapsed().as_secs_f64();
    let soft_map = if soft {
        Some(shadow::compute(
            &tree,
            &light,
            params,
            ShadowMode::Soft,
            &leaves,
            &never,
        )?)
    } else {
        None
    };

    let bvh = MeshBvh::new(&mesh.positions, faces);
    let samples = if soft {
        sphere_samples(params.light_samples)
    } else {
        Vec::new()
    };
    let offset_m = 1e-4 * tree.extent_m();
    let scene = Scene {
        camera: &camera,
        size,
        light: &light,
        far_m: tree.far_m(),
        samples: &samples,
        offset_m,
    };
    let truth = ground_truth(&bvh, &mesh, &scene);

    let means: Vec<[f32; 3]> = leaves.iter().map(|&n| tree.mean(n).to_array()).collect();
    let leaf_of = leaf_per_pixel(&truth, &PointIndex::new(&means));
    let ours = ours_per_pixel(&leaf_of, &hard);
    let covered = truth.iter().flatten().count() as u64;
    let agreement = |ours: &[Option<f32>]| {
        let agree = truth
            .iter()
            .zip(ours)
            .filter(|(t, o)| match (t, o) {
                (Some(t), Some(o)) => t.hard_lit == (*o >= 0.5),
                _ => false,
            })
            .count();
        agree as f64 / covered.max(1) as f64
    };
    let hard_agreement = agreement(&ours);
    let hard_agreement_leaf_bound = {
        let mut votes = vec![[0u64; 2]; leaves.len()];
        for (t, k) in truth.iter().zip(&leaf_of) {
            if let (Some(t), Some(k)) = (t, k) {
                votes[*k][usize::from(t.hard_lit)] += 1;
            }
        }
        votes.iter().map(|v| v[0].max(v[1])).sum::<u64>() as f64 / covered.max(1) as f64
    };

    // The same leaves from the builder's float statistics (the build is deterministic, so
    // the tree is the archive's node for node).
    let unquantized = {
        let built =
            cas_server::sp::build_tree(&mesh, &cas_server::sp::BuildParams::default(), &|_| {})?;
        if built.len() == tree.len() {
            let quant = &archive.codec().quant;
            let floats = OccluderTree::from_sp_tree(&built, quant.bbox_min, quant.bbox_max)?;
            let map = shadow::compute(&floats, &light, params, ShadowMode::Hard, &leaves, &never)?;
            Some(agreement(&ours_per_pixel(&leaf_of, &map)))
        } else {
            None
        }
    };

    let soft_ours = soft_map.as_ref().map(|map| ours_per_pixel(&leaf_of, map));
    let soft_mean_abs_difference = soft_ours.as_ref().map(|ours| {
        truth
            .iter()
            .zip(ours)
            .filter_map(|(t, o)| Some(f64::from((t.as_ref()?.soft_lit - (*o)?).abs())))
            .sum::<f64>()
            / covered.max(1) as f64
    });
    let soft_leaf_bound = soft.then(|| {
        let mut sums = vec![(0f64, 0u64); leaves.len()];
        for (t, k) in truth.iter().zip(&leaf_of) {
            if let (Some(t), Some(k)) = (t, k) {
                sums[*k].0 += f64::from(t.soft_lit);
                sums[*k].1 += 1;
            }
        }
        truth
            .iter()
            .zip(&leaf_of)
            .filter_map(|(t, k)| {
                let (sum, n) = sums[(*k)?];
                Some((f64::from(t.as_ref()?.soft_lit) - sum / n.max(1) as f64).abs())
            })
            .sum::<f64>()
            / covered.max(1) as f64
    });
    let shadowed =
        |v: &mut dyn Iterator<Item = bool>| v.filter(|&s| s).count() as f64 / covered.max(1) as f64;
    let comparison = ShadowComparison {
        model: archive_path
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned()),
        size,
        covered_px: covered,
        queries: leaves.len(),
        truth_shadowed: shadowed(&mut truth.iter().flatten().map(|t| !t.hard_lit)),
        ours_shadowed: shadowed(&mut ours.iter().flatten().map(|&o| o < 0.5)),
        hard_agreement,
        hard_agreement_leaf_bound,
        hard_agreement_unquantized: unquantized,
        hard_seconds,
        soft_mean_abs_difference,
        soft_leaf_bound,
        soft_seconds: soft_map.as_ref().map(|m| m.stats.seconds),
    };

    // Images: soft visibility where computed, else hard.
    let view = |p: &Sample| -> Vec3 {
        let (centre, _) = light.sphere_from(p.point, tree.far_m());
        (centre - p.point).normalize_or_zero()
    };
    let shade = |s: &Sample, visible: f32| -> [u8; 4] {
        let diffuse = s.normal.dot(view(s)).max(0.0);
        let v = (0.15 + 0.85 * diffuse * visible).clamp(0.0, 1.0);
        let g = (v * 255.0).round() as u8;
        [g, g, g, 255]
    };
    let mut images = Images {
        size,
        truth: Vec::with_capacity(truth.len() * 4),
        ours: Vec::with_capacity(truth.len() * 4),
        disagreement: Vec::with_capacity(truth.len() * 4),
    };
    for (i, t) in truth.iter().enumerate() {
        let Some(t) = t else {
            for img in [
                &mut images.truth,
                &mut images.ours,
                &mut images.disagreement,
            ] {
                img.extend([0, 0, 0, 255]);
            }
            continue;
        };
        let truth_v = if soft {
            t.soft_lit
        } else {
            f32::from(u8::from(t.hard_lit))
        };
        let ours_v = match &soft_ours {
            Some(s) => s[i].unwrap_or(1.0),
            None => ours[i].unwrap_or(1.0),
        };
        images.truth.extend(shade(t, truth_v));
        images.ours.extend(shade(t, ours_v));
        let hard_ours = ours[i].unwrap_or(1.0) >= 0.5;
        images.disagreement.extend(match (t.hard_lit, hard_ours) {
            (true, false) => [220, 40, 40, 255],
            (false, true) => [40, 80, 230, 255],
            _ => shade(t, f32::from(u8::from(t.hard_lit))),
        });
    }
    Ok((comparison, images))
}

/// `cas-bench shadows`.
pub fn run_shadows(args: &ShadowArgs) -> anyhow::Result<ShadowComparison> {
    let size = crate::sweep::parse_size(&args.size)?;
    let mut params = if args.thesis {
        ShadowParams::thesis()
    } else {
        ShadowParams::default()
    };
    params.light_samples = shadow::DEFAULT_LIGHT_SAMPLES;
    if let Some(offset) = args.query_offset {
        params.query_offset = offset;
    }
    params.cull_back_faces = args.cull_back_faces;
    let (comparison, images) = compare(
        &args.archive,
        &args.mesh,
        args.light.light(),
        size,
        args.distance,
        args.soft,
        &params,
    )?;
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (name, pixels) in [
            ("truth", &images.truth),
            ("ours", &images.ours),
            ("disagreement", &images.disagreement),
        ] {
            let path = dir.join(format!("{}-{name}.png", comparison.model));
            image::save_buffer(&path, pixels, size[0], size[1], image::ColorType::Rgba8)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    Ok(comparison)
}
