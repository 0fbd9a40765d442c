//! `cas-server build`: the whole path from input files to a `.cas` archive: import (with
//! normals), the tree, classification into codebooks, encoding and the atomic write.
//! [`build_archive`] is the pipeline itself, callable from tests without a process.

use std::path::{Path, PathBuf};
use std::time::Instant;

use cas_protocol::ModelCodec;
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::SpEncoder;
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

pub use super::build_args::{
    BuildArgs, HierarchyArg, SampleKind, parse_codebook_sizes, parse_pca, parse_size,
};
use super::progress::PhaseProgress;
use crate::archive::{ArchiveError, ArchiveParts, UnifiedNodes, write_archive};
use crate::import::{ImportError, ImportOptions, import_paths};
use crate::sp::unified::unified_nodes;
use crate::sp::{
    BuildError, BuildParams, BuildPhase, PcaMode, build_codebooks, build_tree, quant_params,
};

/// Settings of one build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub params: BuildParams,
    pub import: ImportOptions,
    pub point_map: bool,
}

impl From<&BuildArgs> for BuildOptions {
    fn from(args: &BuildArgs) -> Self {
        Self {
            params: BuildParams {
                leaf_size: args.leaf_size,
                codebook_sizes: args.codebook_sizes,
                color: !args.no_color,
                beta: !args.no_beta,
                hierarchy: match args.hierarchy {
                    HierarchyArg::TwoMeans => crate::sp::Hierarchy::TwoMeans,
                    HierarchyArg::Octree => crate::sp::Hierarchy::Octree,
                },
                pca: args.pca,
            },
            import: ImportOptions::default(),
            point_map: !args.no_point_map,
        }
    }
}

#[derive(Debug, Error)]
pub enum PipelineError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error("building the tree: {0}")]
    Build(#[from] BuildError),
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error("differential points: {0}")]
    Dp(#[from] crate::dp::DpError),
    #[error("--pca applies to statistical points; differential points have no Gaussians to unify")]
    PcaForDifferential,
    #[error(transparent)]
    Jobs(#[from] crate::sp::jobs::JobError),
    #[error("--output is required")]
    NoOutput,
}

/// Seconds spent in one phase.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhaseTime {
    pub phase: &'static str,
    pub secs: f64,
    /// Peak resident memory during the phase (Linux; `None` elsewhere).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_bytes: Option<u64>,
}

impl PhaseTime {
    /// A phase that has just ended: its time, and the process's peak memory since the last
    /// phase ended (the kernel's high-water mark, which this then resets).
    pub fn ended(phase: &'static str, secs: f64) -> Self {
        Self {
            phase,
            secs,
            peak_rss_bytes: peak_rss_since_last(),
        }
    }
}

/// VmHWM of this process, then reset (writing 5 to clear_refs); Linux only.
fn peak_rss_since_last() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kib: u64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    // Without the reset the next phase reports the same maximum; the figure is still true.
    let _ = std::fs::write("/proc/self/clear_refs", "5");
    Some(kib * 1024)
}

/// What a build produced.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BuildSummary {
    pub input_points: u64,
    pub nodes: usize,
    pub has_color: bool,
    pub archive_bytes: u64,
    pub phases: Vec<PhaseTime>,
    /// Differential builds: DPs kept by the simplification (`input_points` are the DPs
    /// sampled).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dp_kept: Option<u64>,
    /// Nodes stored unified (`--pca`).
    pub unified_nodes: usize,
}

/// Runs a phase, timing it and telling `progress`.
pub(super) fn phase<T>(
    name: &'static str,
    progress: &dyn PhaseProgress,
    times: &mut Vec<PhaseTime>,
    f: impl FnOnce() -> T,
) -> T {
    progress.begin(name, None);
    let started = Instant::now();
    let out = f();
    progress.end();
    let secs = started.elapsed().as_secs_f64();
    tracing::info!(phase = name, secs = format!("{secs:.2}"), "done");
    times.push(PhaseTime::ended(name, secs));
    out
}

/// `cas-server build`: the statistical or the differential pipeline, as `args.kind` asks.
/// Returns what to print.
pub fn run_build(args: &BuildArgs, progress: &dyn PhaseProgress) -> Result<String, PipelineError> {
    let jobs = args.plan
        || args.subtree.is_some()
        || args.assemble
        || args.subtree_points.is_some()
        || args.work_dir.is_some()
        || args.memory_limit.is_some()
        || (args.kind == SampleKind::Statistical
            && super::build_sizing::too_large_for_memory(args));
    if jobs {
        if args.kind == SampleKind::Differential {
            return Err(PipelineError::Jobs(crate::sp::jobs::JobError::Unsupported(
                "subtree jobs build statistical points only",
            )));
        }
        return super::build_jobs::run(args, progress);
    }
    let output = args.output.as_deref().ok_or(PipelineError::NoOutput)?;
    let summary = match args.kind {
        SampleKind::Statistical => {
            build_archive(&args.inputs, &BuildOptions::from(args), output, progress)
        }
        SampleKind::Differential if args.pca != PcaMode::Separate => {
            Err(PipelineError::PcaForDifferential)
        }
        SampleKind::Differential => {
            super::build_dp::build_dp_archive(&args.inputs, &args.dp_params(), output, progress)
        }
    }?;
    Ok(describe(&summary, output))
}

/// Maps the tree builder's progress reports onto phase bars.
pub(super) fn tree_progress(
    progress: &dyn PhaseProgress,
) -> impl Fn(crate::sp::BuildProgress) + Sync + '_ {
    let current = std::sync::Mutex::new(None::<BuildPhase>);
    move |p: crate::sp::BuildProgress| {
        if let Ok(mut cur) = current.lock()
            && *cur != Some(p.phase)
        {
            *cur = Some(p.phase);
            let name = match p.phase {
                BuildPhase::Split => "build: split",
                BuildPhase::Statistics => "build: statistics",
            };
            progress.begin(name, Some(p.total));
        }
        progress.update(p.done, p.total);
    }
}

/// Imports `inputs`, builds, classifies, encodes and writes the archive to `output`.
pub fn build_archive(
    inputs: &[PathBuf],
    opts: &BuildOptions,
    output: &Path,
    progress: &dyn PhaseProgress,
) -> Result<BuildSummary, PipelineError> {
    opts.params.validate()?;
    let mut times = Vec::new();
    let mut cloud = phase("import + normals", progress, &mut times, || {
        import_paths(inputs, &opts.import)
    })?;
    if !opts.params.color {
        cloud.colors = None;
    }
    tracing::info!(
        points = cloud.positions.len(),
        color = cloud.colors.is_some(),
        "imported"
    );

    let started = Instant::now();
    let on_progress = tree_progress(progress);
    let tree = build_tree(&cloud, &opts.params, &on_progress)?;
    progress.end();
    times.push(PhaseTime::ended("build", started.elapsed().as_secs_f64()));
    tracing::info!(
        nodes = tree.len(),
        secs = format!("{:.2}", started.elapsed().as_secs_f64()),
        "tree built"
    );

    let quant = quant_params(&cloud, &tree);
    finish_archive(
        tree,
        quant,
        Some(cloud),
        up_from_inputs(inputs),
        opts,
        output,
        progress,
        times,
    )
}

/// The tail of a statistical build: codebooks, encoding, the unified correlations (which need
/// the input, `cloud`) and the atomic write.
#[allow(clippy::too_many_arguments)]
pub(super) fn finish_archive(
    tree: crate::sp::SpTree,
    quant: cas_protocol::QuantParams,
    cloud: Option<crate::import::PointCloud>,
    up: Option<cas_protocol::msg::UpAxisHint>,
    opts: &BuildOptions,
    output: &Path,
    progress: &dyn PhaseProgress,
    mut times: Vec<PhaseTime>,
) -> Result<BuildSummary, PipelineError> {
    let codebooks = phase("classify", progress, &mut times, || {
        build_codebooks(&tree.nodes, opts.params.codebook_sizes_for(tree.len()))
    });
    let has_color = tree.nodes.first().is_some_and(|n| n.color.is_some());
    let codec = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant,
        codebooks,
        has_color,
    };
    let input_points = tree.point_count.first().copied().map_or(0, u64::from);
    let records = phase("encode", progress, &mut times, || {
        encode_nodes(&tree.nodes, &codec)
    });
    let unified = match (&cloud, opts.params.pca) {
        (_, PcaMode::Separate) => None,
        (None, _) => {
            return Err(PipelineError::Jobs(crate::sp::jobs::JobError::Unsupported(
                "--pca needs the whole input at once",
            )));
        }
        (Some(cloud), pca) => Some(phase("unified correlations", progress, &mut times, || {
            UnifiedNodes::new(unified_nodes(&tree, &records, &codec, cloud, pca))
        })),
    };
    drop(cloud); // the largest allocation; not needed past here
    let mut parts = ArchiveParts::from_sp_tree(
        &tree,
        codec,
        records,
        opts.params.leaf_size as u32,
        opts.point_map,
    );
    parts.up = up;
    let unified_nodes = unified.as_ref().map_or(0, UnifiedNodes::len);
    parts.unified = unified;
    let nodes = tree.len();
    drop(tree);
    let archive_bytes = phase("write", progress, &mut times, || {
        write_archive(output, &parts)
    })?;
    Ok(BuildSummary {
        input_points,
        nodes,
        has_color,
        archive_bytes,
        phases: times,
        dp_kept: None,
        unified_nodes,
    })
}

/// LAS/LAZ/COPC are z-up by definition (geographic coordinates); other formats say nothing.
pub(super) fn up_from_inputs(inputs: &[PathBuf]) -> Option<cas_protocol::msg::UpAxisHint> {
    let lidar = |p: &PathBuf| {
        p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("las") || e.eq_ignore_ascii_case("laz"))
    };
    (!inputs.is_empty() && inputs.iter().all(lidar)).then_some(cas_protocol::msg::UpAxisHint::Z)
}

/// Classifies and encodes every node, in parallel chunks that keep breadth-first order.
pub(super) fn encode_nodes(nodes: &[cas_protocol::SpNode], codec: &ModelCodec) -> Vec<u8> {
    let encoder = SpEncoder::new(codec);
    let len = encoder.record_len();
    let chunks: Vec<Vec<u8>> = nodes
        .par_chunks(4096)
        .map(|chunk| {
            let mut out = Vec::with_capacity(chunk.len() * len);
            for node in chunk {
                encoder.encode(node, encoder.classify(node), &mut out);
            }
            out
        })
        .collect();
    chunks.concat()
}

/// Human summary printed by the CLI.
pub fn describe(summary: &BuildSummary, output: &Path) -> String {
    let total: f64 = summary.phases.iter().map(|p| p.secs).sum();
    let phases: Vec<String> = summary
        .phases
        .iter()
        .map(|p| match p.peak_rss_bytes {
            Some(bytes) => format!("{} {:.1} s ({} MB)", p.phase, p.secs, bytes >> 20),
            None => format!("{} {:.1} s", p.phase, p.secs),
        })
        .collect();
    if let Some(kept) = summary.dp_kept {
        return format!(
            "wrote {} ({} bytes): {} differential points sampled, {kept} kept, {} nodes, {} colour\nphases: {} (total {total:.1} s)\n",
            output.display(),
            summary.archive_bytes,
            summary.input_points,
            summary.nodes,
            if summary.has_color { "with" } else { "no" },
            phases.join(", "),
        );
    }
    let unified = if summary.unified_nodes > 0 {
        format!(" ({} unified)", summary.unified_nodes)
    } else {
        String::new()
    };
    format!(
        "wrote {} ({} bytes): {} input points, {} nodes{unified}, {} colour\nphases: {} (total {total:.1} s)\n",
        output.display(),
        summary.archive_bytes,
        summary.input_points,
        summary.nodes,
        if summary.has_color { "with" } else { "no" },
        phases.join(", "),
    )
}
