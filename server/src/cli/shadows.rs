//! `cas-server shadows`: hierarchical hard and soft shadows over an archive's decoded nodes
//! (thesis ch. 7), reported as a row of Table 7.1 (nodes, depth, tests per query, times).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use clap::Args;
use glam::Vec3;
use serde::Serialize;
use thiserror::Error;

use crate::archive::{Archive, ArchiveError};
use crate::shadow::{
    self, Light, OccluderTree, QueryCut, ShadowError, ShadowMode, ShadowParams, ShadowStats,
};

/// The light options, shared by every command that takes a light.
#[derive(Args, Clone, Debug, Default)]
#[command(group = clap::ArgGroup::new("source").args(["light", "sun"]))]
pub struct LightArgs {
    /// A point light at X,Y,Z in model coordinates, with an optional radius for soft shadows.
    #[arg(long, value_name = "X,Y,Z[,RADIUS]", value_parser = cas_protocol::msg::parse_light_values, allow_hyphen_values = true)]
    pub light: Option<[f32; 4]>,
    /// A directional light toward DX,DY,DZ, with an optional angular radius in radians.
    #[arg(long, value_name = "DX,DY,DZ[,RADIANS]", value_parser = cas_protocol::msg::parse_light_values, allow_hyphen_values = true)]
    pub sun: Option<[f32; 4]>,
}

impl LightArgs {
    /// The light asked for, if any (not yet validated: [`Light::validated`]).
    pub fn light(&self) -> Option<Light> {
        match (self.light, self.sun) {
            (Some([x, y, z, r]), _) => Some(Light::Point {
                position: Vec3::new(x, y, z),
                radius_m: r,
            }),
            (None, Some([x, y, z, a])) => Some(Light::Directional {
                toward: Vec3::new(x, y, z),
                angular_radius_rad: a,
            }),
            (None, None) => None,
        }
    }
}

/// Arguments of `cas-server shadows`.
#[derive(Args, Clone, Debug)]
pub struct ShadowsArgs {
    /// Statistical point archive.
    #[arg(value_name = "FILE.cas")]
    pub archive: PathBuf,
    #[command(flatten)]
    pub light: LightArgs,
    /// Also compute soft shadows (the light needs a radius).
    #[arg(long)]
    pub soft: bool,
    /// Also compute soft shadows one hard query per light ray, to compare the test counts.
    #[arg(long, requires = "soft")]
    pub per_ray: bool,
    /// Sample points on the light for soft shadows.
    #[arg(long, default_value_t = shadow::DEFAULT_LIGHT_SAMPLES)]
    pub samples: usize,
    /// Query the nodes down to this ‖σ_p‖ (model units) instead of every leaf.
    #[arg(long, value_name = "SIGMA")]
    pub sigma: Option<f32>,
    /// The thesis' settings exactly (flat nodes occlude within τ_d; inner nodes prune at τ_d).
    #[arg(long)]
    pub thesis: bool,
    /// The shadow bias: query points moved this many σ_p¹ along their normal.
    #[arg(long)]
    pub query_offset: Option<f32>,
    /// Shadow query points whose normal faces away from the light without testing them
    /// (§7.4; right only where the normals point outward).
    #[arg(long)]
    pub cull_back_faces: bool,
    /// Do not try the last occluder first.
    #[arg(long)]
    pub no_cache: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Error)]
pub enum ShadowsError {
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error(transparent)]
    Shadow(#[from] ShadowError),
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// One computation's figures.
#[derive(Clone, Debug, Serialize)]
pub struct ModeReport {
    pub mode: ShadowMode,
    #[serde(flatten)]
    pub stats: ShadowStats,
    pub tests_per_occluded: f64,
    pub tests_per_unoccluded: f64,
    pub tests_per_query: f64,
    /// Mean visibility over the queries.
    pub lit_fraction: f64,
}

/// What `shadows` prints: Table 7.1's row for one archive and light.
#[derive(Clone, Debug, Serialize)]
pub struct ShadowsReport {
    pub archive: String,
    pub nodes: usize,
    pub max_depth: u32,
    pub queries: usize,
    pub thesis_settings: bool,
    pub runs: Vec<ModeReport>,
    /// Soft: 1 − hierarchical tests / per-ray tests (the thesis: up to 70 %).
    pub soft_test_reduction: Option<f64>,
    /// Soft: mean |hierarchical − per-ray| visibility.
    pub soft_mean_difference: Option<f64>,
}

/// Opens the archive, computes what was asked and renders the report.
pub fn run(args: &ShadowsArgs) -> Result<String, ShadowsError> {
    let archive = Archive::open(&args.archive)?;
    let tree = OccluderTree::from_archive(&archive)?;
    let light = args.light.light().ok_or(ShadowError::BadLight(
        "give --light X,Y,Z[,RADIUS] or --sun DX,DY,DZ[,RADIANS]",
    ))?;
    let mut params = if args.thesis {
        ShadowParams::thesis()
    } else {
        ShadowParams::default()
    };
    params.light_samples = args.samples;
    if let Some(offset) = args.query_offset {
        params.query_offset = offset;
    }
    params.cull_back_faces = args.cull_back_faces;
    params.occluder_cache = !args.no_cache;
    let cut = args.sigma.map_or(QueryCut::Leaves, QueryCut::Sigma);
    let queries = shadow::query_cut(&tree, cut)?;
    let never = AtomicBool::new(false);
    let mut modes = vec![ShadowMode::Hard];
    if args.soft {
        modes.push(ShadowMode::Soft);
    }
    if args.per_ray {
        modes.push(ShadowMode::SoftPerRay);
    }
    let mut maps = Vec::new();
    for &mode in &modes {
        maps.push((
            mode,
            shadow::compute(&tree, &light, &params, mode, &queries, &never)?,
        ));
    }
    let find = |m: ShadowMode| maps.iter().find(|(mode, _)| *mode == m).map(|(_, map)| map);
    let (soft_test_reduction, soft_mean_difference) =
        match (find(ShadowMode::Soft), find(ShadowMode::SoftPerRay)) {
            (Some(h), Some(r)) => {
                let tests = |s: &ShadowStats| (s.tests_occluded + s.tests_unoccluded) as f64;
                let diff = h
                    .visibility
                    .iter()
                    .zip(&r.visibility)
                    .map(|(a, b)| f64::from((a - b).abs()))
                    .sum::<f64>()
                    / h.visibility.len().max(1) as f64;
                (
                    Some(1.0 - tests(&h.stats) / tests(&r.stats).max(1.0)),
                    Some(diff),
                )
            }
            _ => (None, None),
        };
    let runs = maps
        .iter()
        .map(|(mode, map)| ModeReport {
            mode: *mode,
            stats: map.stats,
            tests_per_occluded: map.stats.tests_per_occluded(),
            tests_per_unoccluded: map.stats.tests_per_unoccluded(),
            tests_per_query: map.stats.tests_per_query(),
            lit_fraction: map.visibility.iter().map(|&v| f64::from(v)).sum::<f64>()
                / map.visibility.len().max(1) as f64,
        })
        .collect();
    let report = ShadowsReport {
        archive: args.archive.display().to_string(),
        nodes: tree.len(),
        max_depth: tree.max_depth(),
        queries: queries.len(),
        thesis_settings: args.thesis,
        runs,
        soft_test_reduction,
        soft_mean_difference,
    };
    if args.json {
        Ok(serde_json::to_string_pretty(&report)? + "\n")
    } else {
        Ok(describe(&report))
    }
}

fn describe(r: &ShadowsReport) -> String {
    let mut out = format!(
        "archive              {}\nnodes                {}\nmax depth            {}\nqueries              {}{}\n",
        r.archive,
        r.nodes,
        r.max_depth,
        r.queries,
        if r.thesis_settings {
            " (thesis settings)"
        } else {
            ""
        }
    );
    for run in &r.runs {
        out.push_str(&format!(
            "{:<13}        lit {:.1} %, occluded {} ({} culled); tests per query: occluded {:.1}, not occluded {:.1}, overall {:.1}; {:.2} s\n",
            format!("{:?}", run.mode).to_lowercase(),
            100.0 * run.lit_fraction,
            run.stats.occluded,
            run.stats.culled,
            run.tests_per_occluded,
            run.tests_per_unoccluded,
            run.tests_per_query,
            run.stats.seconds,
        ));
    }
    if let (Some(red), Some(diff)) = (r.soft_test_reduction, r.soft_mean_difference) {
        out.push_str(&format!(
            "soft vs per ray      {:.0} % fewer tests, mean visibility difference {:.4}\n",
            100.0 * red,
            diff
        ));
    }
    out
}
