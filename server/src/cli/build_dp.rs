//! `cas-server build --kind differential`: a triangle mesh (OBJ, PLY, OFF) or bicubic Bezier
//! patches (`.bpt`) to a differential `.cas` archive: sampling with curvature, rectangles
//! from ε and δ, simplification, the tree, encoding and the atomic write (`crate::dp`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::build::{BuildSummary, PhaseTime, PipelineError};
use super::progress::PhaseProgress;
use crate::archive::write_archive;
use crate::dp::{DpError, DpInput, DpParams, archive_parts, build_dp_set, read_bpt};
use crate::import::{ImportOptions, import_paths};

/// Whether `inputs` are Bezier patch files (all of them must be).
fn is_patch_input(inputs: &[PathBuf]) -> Result<bool, DpError> {
    let is_bpt = |p: &PathBuf| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bpt"));
    match (inputs.iter().filter(|p| is_bpt(p)).count(), inputs.len()) {
        (0, _) => Ok(false),
        (1, 1) => Ok(true),
        _ => Err(DpError::BadParam {
            name: "inputs",
            value: inputs.len() as f64,
            reason: "differential points are built from one .bpt patch file or from meshes, not a mix",
        }),
    }
}

/// Builds the DPs of `inputs` with `params` and writes the archive to `output`.
pub fn build_dp_archive(
    inputs: &[PathBuf],
    params: &DpParams,
    output: &Path,
    progress: &dyn PhaseProgress,
) -> Result<BuildSummary, PipelineError> {
    let mut times = Vec::new();
    let mut timed = |phase: &'static str, started: Instant| {
        progress.end();
        times.push(PhaseTime::ended(phase, started.elapsed().as_secs_f64()));
    };
    let started = Instant::now();
    progress.begin("read input", None);
    let patches = is_patch_input(inputs)?;
    let set = if patches {
        let patches = read_bpt(&inputs[0])?;
        timed("read input", started);
        progress.begin("differential points", None);
        build_dp_set(DpInput::Patches(&patches), params)?
    } else {
        let opts = ImportOptions {
            compute_normals: false,
            ..ImportOptions::default()
        };
        let cloud = import_paths(inputs, &opts)?;
        timed("read input", started);
        progress.begin("differential points", None);
        build_dp_set(DpInput::Mesh(&cloud), params)?
    };
    let stats = &set.stats;
    progress.end();
    for (phase, secs) in [
        ("sampling + curvature", stats.sampling_s),
        ("simplification", stats.simplify_s),
        ("tree", stats.tree_s),
    ] {
        times.push(PhaseTime::ended(phase, secs));
    }
    tracing::info!(
        sampled = stats.sampled,
        kept = stats.simplified,
        "differential points built"
    );
    let started = Instant::now();
    progress.begin("encode + write", None);
    // The Newell teaset (like every .bpt we know) is modelled z-up.
    let up = patches.then_some(cas_protocol::msg::UpAxisHint::Z);
    let parts = archive_parts(&set, params.epsilon, up)?;
    let archive_bytes = write_archive(output, &parts)?;
    progress.end();
    times.push(PhaseTime::ended(
        "encode + write",
        started.elapsed().as_secs_f64(),
    ));
    Ok(BuildSummary {
        input_points: stats.sampled as u64,
        nodes: set.tree.nodes.len(),
        has_color: parts.codec.has_color,
        archive_bytes,
        phases: times,
        dp_kept: Some(stats.simplified as u64),
        unified_nodes: 0,
    })
}
