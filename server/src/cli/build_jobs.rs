//! `cas-server build` as subtree jobs (`sp::jobs`): the whole build in one command
//! (`--subtree-points`, resumable with `--work-dir`), or one step of it (`--plan`,
//! `--subtree K`, `--assemble`) for a scheduler that spreads the subtrees over machines.

use std::path::{Path, PathBuf};
use std::time::{Instant, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use cas_protocol::ModelCodec;
use cas_protocol::quant::ModelKind;
use cas_protocol::sp::SpEncoder;

use super::build::{
    BuildArgs, BuildOptions, BuildSummary, PhaseTime, PipelineError, describe, encode_nodes, phase,
    tree_progress, up_from_inputs,
};
use super::progress::PhaseProgress;
use crate::archive::{ArchiveParts, write_archive};
use crate::import::{import_paths, tiled};
use crate::sp::jobs::{self, JobError, Plan, WorkDir};
use crate::sp::{build_codebooks_from, quant_params_for};

/// Points per subtree job when only `--work-dir` is given: a subtree job then holds about
/// 100 MB.
pub const DEFAULT_SUBTREE_POINTS: usize = 1 << 20;

/// Bytes per input point an in-memory build of a scan peaks at (import, normals and tree).
const IN_MEMORY_BYTES_PER_POINT: u64 = 100;
/// Share of the machine's memory a build may take when no `--memory-limit` is given.
const DEFAULT_MEMORY_SHARE: f64 = 0.6;
/// Bytes per point of a tile while its normals are estimated (records, positions, normals,
/// the neighbour graph and grid, the halo).
const TILE_BYTES_PER_POINT: u64 = 200;
/// Bytes per point of a subtree while it is split or assembled (its partition as records and
/// as arrays, its nodes and their statistics).
const SUBTREE_BYTES_PER_POINT: u64 = 250;
/// Bytes per input point the plan step holds whatever the limit (positions in input order
/// and where each point went), and about what the assembly holds (the point order, the
/// topology, the σ values and the records of every node).
pub const PLAN_BYTES_PER_POINT: u64 = 20;

/// This machine's memory, from /proc/meminfo (Linux).
fn machine_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

fn default_memory_limit() -> u64 {
    machine_memory_bytes().map_or(8 << 30, |b| (b as f64 * DEFAULT_MEMORY_SHARE) as u64)
}

/// Whether `args`' inputs are scans that an in-memory build would not fit (then `build` runs
/// out of core by itself).
pub fn too_large_for_memory(args: &BuildArgs) -> bool {
    tiled::can_tile(&args.inputs)
        && tiled::header_points(&args.inputs)
            .is_ok_and(|n| n.saturating_mul(IN_MEMORY_BYTES_PER_POINT) > default_memory_limit())
}

/// What the assembly step needs beyond the plan, and what a resumed build must match.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Settings {
    codebook_sizes: [usize; 3],
    point_map: bool,
    z_up: bool,
    color: bool,
    /// Each input as (path, bytes, modification time in s): a resumed build refuses a plan
    /// made from other files.
    inputs: Vec<(String, u64, u64)>,
    subtree_points: usize,
    /// Imported in tiles (the normals differ from an in-memory import's near tile edges).
    tiled: bool,
}

fn settings_of(
    args: &BuildArgs,
    opts: &BuildOptions,
    subtree_points: usize,
    tiled: bool,
) -> Result<Settings, PipelineError> {
    let mut inputs = Vec::new();
    for path in &args.inputs {
        let meta = std::fs::metadata(path).map_err(|source| JobError::Io {
            path: path.clone(),
            source,
        })?;
        let modified = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_secs());
        inputs.push((path.display().to_string(), meta.len(), modified));
    }
    Ok(Settings {
        codebook_sizes: opts.params.codebook_sizes,
        point_map: opts.point_map,
        z_up: up_from_inputs(&args.inputs).is_some(),
        color: opts.params.color,
        inputs,
        subtree_points,
        tiled,
    })
}

fn read_settings(dir: &WorkDir, plan: &Plan) -> Result<Settings, PipelineError> {
    serde_json::from_str(&plan.settings).map_err(|e| {
        PipelineError::Jobs(JobError::Corrupt {
            path: dir.plan_path(),
            why: format!("its build settings do not read: {e}"),
        })
    })
}

/// `build` with any of the job flags.
pub fn run(args: &BuildArgs, progress: &dyn PhaseProgress) -> Result<String, PipelineError> {
    let opts = BuildOptions::from(args);
    opts.params.validate()?;
    // A memory limit, given or (for a scan too large for memory) the default, sizes the
    // tiles and subtrees.
    let limit = args
        .memory_limit
        .or_else(|| too_large_for_memory(args).then(default_memory_limit));
    let tiled = limit.is_some() && tiled::can_tile(&args.inputs);
    // The plan and the assembly hold about PLAN_BYTES_PER_POINT for every input point
    // whatever the limit; a subtree gets what is left.
    let input_points = if tiled {
        tiled::header_points(&args.inputs)?
    } else {
        0
    };
    let subtree_points = match (args.subtree_points, limit) {
        (Some(n), _) => n,
        (None, Some(limit)) => {
            let spare = limit.saturating_sub(input_points.saturating_mul(PLAN_BYTES_PER_POINT));
            ((spare / SUBTREE_BYTES_PER_POINT) as usize)
                .clamp(jobs::MIN_SUBTREE_POINTS, DEFAULT_SUBTREE_POINTS * 16)
        }
        (None, None) => DEFAULT_SUBTREE_POINTS,
    };
    let tile_points = limit.map_or(usize::MAX, |l| (l / TILE_BYTES_PER_POINT) as usize);
    if let Some(k) = args.subtree {
        let dir = work_dir(args)?;
        let plan = jobs::read_plan(&dir)?;
        let on_progress = tree_progress(progress);
        jobs::split_subtree(&dir, &plan, k, &on_progress)?;
        progress.end();
        return Ok(format!(
            "subtree {k} of {} done ({} points)\n",
            plan.subtrees.len(),
            plan.subtrees[k].count
        ));
    }
    if args.plan {
        let dir = work_dir(args)?;
        let settings = settings_of(args, &opts, subtree_points, tiled)?;
        let plan = make_plan(
            args,
            &opts,
            &settings,
            tile_points,
            limit,
            &dir,
            progress,
            &mut Vec::new(),
        )?;
        return Ok(format!(
            "planned {} subtree jobs in {} ({} points; the top holds {} nodes)\n\
             next: cas-server build --work-dir {dir} --subtree K, for K in 0..{}, in any order \
             or in parallel; then cas-server build --work-dir {dir} --assemble -o OUT.cas\n",
            plan.subtrees.len(),
            dir.root().display(),
            plan.input_points,
            plan.top.len(),
            plan.subtrees.len(),
            dir = dir.root().display(),
        ));
    }
    let output = args.output.as_deref().ok_or(PipelineError::NoOutput)?;
    if args.assemble {
        let dir = work_dir(args)?;
        let plan = jobs::read_plan(&dir)?;
        let settings = read_settings(&dir, &plan)?;
        let summary = assemble(&dir, &plan, &settings, &opts, output, progress, Vec::new())?;
        return Ok(describe(&summary, output));
    }

    // The whole build, resuming from a plan and finished subtrees already in the folder.
    let temp;
    let (dir, explicit) = match &args.work_dir {
        Some(path) => (WorkDir::create(path)?, true),
        None => {
            let parent = output
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            temp = tempfile::Builder::new()
                .prefix(".cas-build-")
                .tempdir_in(parent)
                .map_err(|source| JobError::Io {
                    path: parent.to_path_buf(),
                    source,
                })?;
            (WorkDir::open(temp.path()), false)
        }
    };
    let settings = settings_of(args, &opts, subtree_points, tiled)?;
    let mut times = Vec::new();
    let plan = match jobs::read_plan(&dir) {
        Ok(plan) if read_settings(&dir, &plan).ok().as_ref() == Some(&settings) => {
            let done = (0..plan.subtrees.len())
                .filter(|&k| jobs::is_split(&dir, k))
                .count();
            tracing::info!(
                "resuming the plan in {}: {done} of {} subtrees done",
                dir.root().display(),
                plan.subtrees.len()
            );
            plan
        }
        Ok(_) => {
            return Err(PipelineError::Jobs(JobError::Corrupt {
                path: dir.plan_path(),
                why: "a plan for other inputs or settings is here; remove the folder or pick another --work-dir".into(),
            }));
        }
        Err(JobError::NoPlan(_)) => make_plan(
            args,
            &opts,
            &settings,
            tile_points,
            limit,
            &dir,
            progress,
            &mut times,
        )?,
        Err(e) => return Err(e.into()),
    };
    let started = Instant::now();
    let todo: Vec<usize> = (0..plan.subtrees.len())
        .filter(|&k| !jobs::is_split(&dir, k))
        .collect();
    progress.begin("subtree jobs", Some(plan.input_points));
    let mut done_points: u64 = plan
        .subtrees
        .iter()
        .enumerate()
        .filter(|(k, _)| !todo.contains(k))
        .map(|(_, s)| u64::from(s.count))
        .sum();
    for &k in &todo {
        jobs::split_subtree(&dir, &plan, k, &|_| {})?;
        done_points += u64::from(plan.subtrees[k].count);
        progress.update(done_points, plan.input_points);
    }
    progress.end();
    times.push(PhaseTime::ended(
        "subtree jobs",
        started.elapsed().as_secs_f64(),
    ));
    let summary = assemble(&dir, &plan, &settings, &opts, output, progress, times)?;
    // A temporary folder goes with `temp`; a named one is emptied once the archive is out.
    if explicit && let Err(e) = dir.clear() {
        tracing::warn!("{e}");
    }
    Ok(describe(&summary, output))
}

fn work_dir(args: &BuildArgs) -> Result<WorkDir, PipelineError> {
    let path: &PathBuf =
        args.work_dir
            .as_ref()
            .ok_or(PipelineError::Jobs(JobError::Unsupported(
                "this step needs --work-dir",
            )))?;
    Ok(WorkDir::create(path)?)
}

#[allow(clippy::too_many_arguments)]
fn make_plan(
    args: &BuildArgs,
    opts: &BuildOptions,
    settings: &Settings,
    tile_points: usize,
    limit: Option<u64>,
    dir: &WorkDir,
    progress: &dyn PhaseProgress,
    times: &mut Vec<PhaseTime>,
) -> Result<Plan, PipelineError> {
    let text = serde_json::to_string(settings).map_err(|e| JobError::Corrupt {
        path: dir.plan_path(),
        why: format!("cannot write the settings: {e}"),
    })?;
    let on_progress = tree_progress(progress);
    check_space(args, dir)?;
    if settings.tiled {
        let n = tiled::header_points(&args.inputs)?;
        if let Some(limit) = limit
            && n.saturating_mul(PLAN_BYTES_PER_POINT) > limit
        {
            return Err(PipelineError::Jobs(JobError::MemoryLimit {
                limit,
                points: n,
                need: n * PLAN_BYTES_PER_POINT,
            }));
        }
        let started = Instant::now();
        let current = std::sync::Mutex::new(String::new());
        let tile_progress = |phase: &str, done: u64, total: u64| {
            if let Ok(mut cur) = current.lock()
                && *cur != phase
            {
                *cur = phase.to_owned();
                progress.begin(phase, Some(total));
            }
            progress.update(done, total);
        };
        let scan = tiled::import_tiled(
            &args.inputs,
            &opts.import,
            tile_points,
            &dir.root().join("tiles"),
            &tile_progress,
        )?;
        progress.end();
        tracing::info!(
            tiles = scan.tiles,
            grid = ?scan.grid,
            halo_copies = scan.halo_copies,
            halo_width = scan.halo_width,
            "imported in tiles"
        );
        times.push(PhaseTime::ended(
            "import in tiles + normals",
            started.elapsed().as_secs_f64(),
        ));
        let started = Instant::now();
        let input = scan.plan_input()?;
        // The tiles go as the last pass reads them: tiles and partitions are each about the
        // size of the input, and need not be on disk together.
        let mut feed = |sink: &mut dyn FnMut(jobs::PointRecord) -> Result<(), JobError>,
                        last: bool| scan.feed(sink, last);
        let plan = jobs::plan_streamed(
            input,
            &mut feed,
            &opts.params,
            settings.subtree_points,
            text,
            dir,
            &on_progress,
        );
        scan.remove();
        let plan = plan?;
        progress.end();
        times.push(PhaseTime::ended("plan", started.elapsed().as_secs_f64()));
        return Ok(plan);
    }
    let started = Instant::now();
    progress.begin("import + normals", None);
    let mut cloud = import_paths(&args.inputs, &opts.import)?;
    progress.end();
    times.push(PhaseTime::ended(
        "import + normals",
        started.elapsed().as_secs_f64(),
    ));
    if !opts.params.color {
        cloud.colors = None;
    }
    let started = Instant::now();
    let plan = jobs::plan(
        &cloud,
        &opts.params,
        settings.subtree_points,
        text,
        dir,
        &on_progress,
    )?;
    progress.end();
    times.push(PhaseTime::ended("plan", started.elapsed().as_secs_f64()));
    Ok(plan)
}

/// Work-folder bytes per input point at the most: tiles (a record each, plus halo copies)
/// are removed as the partitions (a record each) are written, then the subtrees' nodes.
const WORK_BYTES_PER_POINT: u64 = 48;

/// Refuses to start a build whose work files would not fit where they go.
fn check_space(args: &BuildArgs, dir: &WorkDir) -> Result<(), JobError> {
    let points = if tiled::can_tile(&args.inputs) {
        tiled::header_points(&args.inputs).unwrap_or(0)
    } else {
        // Other formats are read whole first; their files' size bounds their points.
        args.inputs
            .iter()
            .filter_map(|p| std::fs::metadata(p).ok())
            .map(|m| m.len() / 12)
            .sum()
    };
    let need = points.saturating_mul(WORK_BYTES_PER_POINT);
    match jobs::free_bytes(dir.root()) {
        Some(free) if free < need => Err(JobError::NoSpace {
            path: dir.root().to_path_buf(),
            free,
            points,
            need,
        }),
        _ => Ok(()),
    }
}

/// The assembly and the archive, holding one subtree's nodes at a time: the codebooks come
/// from the nodes' σ values alone, the records are encoded run by run in preorder and then
/// put in breadth-first order.
fn assemble(
    dir: &WorkDir,
    plan: &Plan,
    settings: &Settings,
    opts: &BuildOptions,
    output: &Path,
    progress: &dyn PhaseProgress,
    mut times: Vec<PhaseTime>,
) -> Result<BuildSummary, PipelineError> {
    let started = Instant::now();
    let on_progress = tree_progress(progress);
    let tree = jobs::assemble_streamed(dir, plan, &on_progress)?;
    progress.end();
    times.push(PhaseTime::ended(
        "assemble",
        started.elapsed().as_secs_f64(),
    ));
    let nodes = tree.len();
    let params = crate::sp::BuildParams {
        leaf_size: plan.leaf_size as usize,
        codebook_sizes: settings.codebook_sizes,
        color: settings.color,
        beta: plan.beta,
        ..opts.params.clone()
    };
    let (codebooks, means) = phase("classify", progress, &mut times, || {
        let mut sigma_p = Vec::with_capacity(nodes);
        let mut sigma_n = Vec::with_capacity(nodes);
        let mut sigma_c = Vec::new();
        let mut means = Vec::with_capacity(nodes);
        tree.for_each_preorder(&mut |n| {
            sigma_p.push(n.sigma_p.to_array());
            sigma_n.push(n.sigma_n.to_array());
            if let Some(c) = &n.color {
                sigma_c.push(c.sigma_c.to_array());
            }
            means.push(n.mu_p.to_array());
        })?;
        // Every node has colour or none does; either way the breadth-first order applies.
        let sigma_c = if sigma_c.len() == nodes {
            tree.to_breadth_first(sigma_c)
        } else {
            sigma_c
        };
        let books = build_codebooks_from(
            tree.to_breadth_first(sigma_p),
            tree.to_breadth_first(sigma_n),
            sigma_c,
            params.codebook_sizes_for(nodes),
        );
        Ok::<_, JobError>((books, means))
    })?;
    let has_color = plan.has_color;
    let codec = ModelCodec {
        dp: None,
        kind: ModelKind::Statistical,
        quant: quant_params_for(plan.offset, plan.points_bbox, &means),
        codebooks,
        has_color,
    };
    drop(means);
    let records = phase("encode", progress, &mut times, || {
        let mut preorder = Vec::new();
        tree.for_each_run(&mut |run| preorder.extend(encode_nodes(run, &codec)))?;
        let len = SpEncoder::new(&codec).record_len();
        tree.records_to_breadth_first(&preorder, len)
            .ok_or(JobError::Corrupt {
                path: dir.root().to_path_buf(),
                why: "the node files hold another number of nodes than the tree".into(),
            })
    })?;
    let mut parts = ArchiveParts::from_sp_tree(
        &tree.topology,
        codec,
        records,
        plan.leaf_size,
        settings.point_map,
    );
    drop(tree);
    parts.up = settings.z_up.then_some(cas_protocol::msg::UpAxisHint::Z);
    let archive_bytes = phase("write", progress, &mut times, || {
        write_archive(output, &parts)
    })?;
    Ok(BuildSummary {
        input_points: plan.input_points,
        nodes,
        has_color,
        archive_bytes,
        phases: times,
        dp_kept: None,
        unified_nodes: 0,
    })
}
