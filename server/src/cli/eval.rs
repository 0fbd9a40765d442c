//! `cas-server eval`: the §6.2.3 quality measures of an archive against the input it was built
//! from, at one cut or a sweep of cuts (a rate–distortion curve), as text, JSON or CSV.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use thiserror::Error;

use super::progress::PhaseProgress;
use crate::archive::{Archive, ArchiveError};
use crate::eval::{
    CutSpec, EvalError, EvalReport, Matching, Pca, SplitPriority, evaluate_cuts_with,
};
use crate::import::{ImportError, ImportOptions, import_paths};

/// Arguments of `cas-server eval`.
#[derive(Args, Clone, Debug)]
pub struct EvalArgs {
    /// Archive to measure.
    #[arg(value_name = "FILE.cas")]
    pub archive: PathBuf,
    /// The input files the archive was built from (same files, same order).
    #[arg(long, required = true, num_args = 1.., value_name = "INPUT")]
    pub against: Vec<PathBuf>,
    /// Cut at this depth (nodes at depth L plus shallower leaves); default: all leaves.
    #[arg(long, value_name = "L", conflicts_with = "levels")]
    pub level: Option<u32>,
    /// Several cuts for a rate–distortion sweep, e.g. `8,10,12,leaves`.
    #[arg(long, value_name = "A,B,..", value_delimiter = ',', value_parser = parse_level)]
    pub levels: Vec<LevelArg>,
    /// Greedy cuts under bit budgets instead of levels, in bits per input point (node records
    /// only), e.g. `1,2.5,4`: nodes are split largest first (see --priority).
    #[arg(long, value_name = "B,..", value_delimiter = ',', conflicts_with_all = ["level", "levels"])]
    pub bpv: Vec<f64>,
    /// What a greedy cut splits first: `size` (points × σ_p¹², best on the thesis measure) or
    /// `thickness` (points × σ_p³², best on point-to-plane).
    #[arg(long, value_enum, default_value = "size")]
    pub priority: PriorityArg,
    /// How cut nodes generate normals and colours: `as-built` (the archive's unified nodes
    /// with their stored correlations, the rest separate), `separate` (every node), or
    /// `unified` (every node conditioned on position, with correlations estimated from its own
    /// points, unquantized; needs the archive's point map).
    #[arg(long, value_enum, default_value = "as-built")]
    pub pca: PcaArg,
    /// Print JSON (one object; an array with --levels or --bpv).
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// Print CSV with a header row.
    #[arg(long)]
    pub csv: bool,
}

/// `--priority`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PriorityArg {
    Thickness,
    Size,
}

/// `--pca`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PcaArg {
    AsBuilt,
    Separate,
    Unified,
}

/// A cut depth, or all leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelArg(pub Option<u32>);

fn parse_level(text: &str) -> Result<LevelArg, String> {
    match text.trim() {
        "leaves" | "leaf" => Ok(LevelArg(None)),
        t => t
            .parse()
            .map(|l| LevelArg(Some(l)))
            .map_err(|e| format!("{t:?}: {e} (a depth or \"leaves\")")),
    }
}

#[derive(Debug, Error)]
pub enum EvalCliError {
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error(transparent)]
    Eval(#[from] EvalError),
    #[error("encoding JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Measures and renders the result.
pub fn run(args: &EvalArgs, progress: &dyn PhaseProgress) -> Result<String, EvalCliError> {
    let started = Instant::now();
    let archive = Archive::open(&args.archive)?;
    progress.begin("import + normals", None);
    let cloud = import_paths(&args.against, &ImportOptions::default());
    progress.end();
    let cloud = cloud?;
    let priority = match args.priority {
        PriorityArg::Thickness => SplitPriority::Thickness,
        PriorityArg::Size => SplitPriority::Size,
    };
    let cuts: Vec<CutSpec> = if !args.bpv.is_empty() {
        args.bpv
            .iter()
            .map(|&b| CutSpec::Bits {
                bits_per_vertex: b,
                priority,
            })
            .collect()
    } else if args.levels.is_empty() {
        vec![CutSpec::Level(args.level)]
    } else {
        args.levels.iter().map(|l| CutSpec::Level(l.0)).collect()
    };
    let on_phase = |name: &str| {
        tracing::debug!(phase = name, "eval");
        progress.begin(name, None);
    };
    let pca = match args.pca {
        PcaArg::Separate => Pca::Separate,
        PcaArg::Unified => Pca::Unified,
        PcaArg::AsBuilt => Pca::AsBuilt,
    };
    let reports = evaluate_cuts_with(&archive, &cloud, &cuts, pca, &on_phase)?;
    progress.end();
    tracing::info!(
        secs = format!("{:.2}", started.elapsed().as_secs_f64()),
        "evaluated"
    );
    if args.json {
        return Ok(if args.levels.is_empty() && args.bpv.is_empty() {
            serde_json::to_string_pretty(&reports.first())?
        } else {
            serde_json::to_string_pretty(&reports)?
        } + "\n");
    }
    if args.csv {
        return Ok(csv(&reports));
    }
    Ok(reports.iter().map(describe).collect::<Vec<_>>().join("\n"))
}

const CSV_HEADER: &str = "level,nodes_in_cut,generated_points,rms,psnr_db,rms_plane,psnr_plane_db,\
                          rms_reverse,psnr_reverse_db,bits_per_vertex,codebook_bytes,peak,matching,selection,\
                          normal_error_deg,color_psnr_db,pca";

fn csv(reports: &[EvalReport]) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in reports {
        out.push_str(&format!(
            "{},{},{},{:e},{:.3},{:e},{:.3},{:e},{:.3},{:.4},{},{:e},{},{},{},{},{}\n",
            r.level,
            r.nodes_in_cut,
            r.generated_points,
            r.rms,
            r.psnr_db,
            r.rms_plane,
            r.psnr_plane_db,
            r.rms_reverse,
            r.psnr_reverse_db,
            r.bits_per_vertex,
            r.codebook_bytes,
            r.peak,
            matching_name(r.matching),
            r.selection,
            optional(r.normal_error_deg),
            optional(r.color_psnr_db),
            pca_name(r.pca),
        ));
    }
    out
}

/// An optional figure as CSV: three decimals, or empty.
fn optional(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.3}")).unwrap_or_default()
}

fn pca_name(p: Pca) -> &'static str {
    match p {
        Pca::Separate => "separate",
        Pca::Unified => "unified",
        Pca::AsBuilt => "as_built",
    }
}

fn matching_name(m: Matching) -> &'static str {
    match m {
        Matching::NodePoints => "node_points",
        Matching::WholeModel => "whole_model",
    }
}

fn describe(r: &EvalReport) -> String {
    let matching = match r.matching {
        Matching::NodePoints => "nearest original point of the same node",
        Matching::WholeModel => {
            "nearest input point of the whole model (the archive has no point map, so this is \
             not the node-restricted thesis measure)"
        }
    };
    format!(
        "{} cut, depth {}: {} nodes, {} generated points\n\
         \x20 thesis PSNR   {:7.2} dB  (RMS {:.4e}; {matching})\n\
         \x20 plane PSNR    {:7.2} dB  (RMS {:.4e}; to the tangent plane of the nearest input point)\n\
         \x20 reverse PSNR  {:7.2} dB  (RMS {:.4e}; input → nearest generated point)\n\
         \x20 normal error  {}  (mean angle to the match's normal; {} Gaussians)\n\
         \x20 colour PSNR   {}  (against the match's colour, 8-bit peak)\n\
         \x20 peak (bbox diagonal) {:.4e}\n\
         \x20 bits/vertex   {:.3} (node records of the cut; codebooks {} bytes more)\n",
        r.selection,
        r.level,
        r.nodes_in_cut,
        r.generated_points,
        r.psnr_db,
        r.rms,
        r.psnr_plane_db,
        r.rms_plane,
        r.psnr_reverse_db,
        r.rms_reverse,
        r.normal_error_deg
            .map_or("   none   ".to_owned(), |v| format!("{v:7.2} deg")),
        pca_name(r.pca),
        r.color_psnr_db
            .map_or("   none   ".to_owned(), |v| format!("{v:7.2} dB ")),
        r.peak,
        r.bits_per_vertex,
        r.codebook_bytes,
    )
}
