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
use super::build_sizing::Sizing;
use super::progress::PhaseProgress;
use crate::archive::{ArchiveParts, write_archive};
use crate::import::{import_paths, tiled};
use crate::sp::jobs::{self, JobError, Plan, WorkDir};
use crate::sp::{build_codebooks_from, quant_params_for};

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
    sizing: &Sizing,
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
        subtree_points: sizing.subtree_points,
        tiled: sizing.tiled,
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
    let sizing = Sizing::of(args)?;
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
        let settings = settings_of(args, &opts, &sizing)?;
        let plan = make_plan(
            args,
            &opts,
            &settings,
            &sizing,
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
    let _temp_lock;
    let (dir, explicit) = match &args.work_dir {
        Some(path) => (WorkDir::create(path)?, true),
        None => {
            let parent = output
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            crate::archive::stale::remove_abandoned_temps(parent);
            temp = tempfile::Builder::new()
                .prefix(crate::archive::stale::BUILD_DIR_PREFIX)
                .tempdir_in(parent)
                .map_err(|source| JobError::Io {
                    path: parent.to_path_buf(),
                    source,
                })?;
            // Marks the folder as in use until the build ends (and `temp` removes it).
            _temp_lock = crate::archive::stale::lock_build_dir(temp.path()).map_err(|source| {
                JobError::Io {
                    path: temp.path().to_path_buf(),
                    source,
                }
            })?;
            (WorkDir::open(temp.path()), false)
        }
    };
    let settings = settings_of(args, &opts, &sizing)?;
    let mut times = Vec::new();
    let mut resumed = false;
    let plan = match jobs::read_plan(&dir) {
        Ok(plan) if read_settings(&dir, &plan).ok().as_ref() == Some(&settings) => {
            resumed = true;
            plan
        }
        Ok(_) => {
            return Err(PipelineError::Jobs(JobError::Corrupt {
                path: dir.plan_path(),
                why: "a plan for other inputs or settings is here; remove the folder or pick another --work-dir".into(),
            }));
        }
        Err(JobError::NoPlan(_)) => {
            make_plan(args, &opts, &settings, &sizing, &dir, progress, &mut times)?
        }
        Err(e) => return Err(e.into()),
    };
    let started = Instant::now();
    let todo: Vec<usize> = (0..plan.subtrees.len())
        .filter(|&k| !jobs::is_split(&dir, k))
        .collect();
    if resumed {
        tracing::info!(
            "resuming the plan in {}: {} of {} subtrees done",
            dir.root().display(),
            plan.subtrees.len() - todo.len(),
            plan.subtrees.len()
        );
    }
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

fn make_plan(
    args: &BuildArgs,
    opts: &BuildOptions,
    settings: &Settings,
    sizing: &Sizing,
    dir: &WorkDir,
    progress: &dyn PhaseProgress,
    times: &mut Vec<PhaseTime>,
) -> Result<Plan, PipelineError> {
    let text = serde_json::to_string(settings).map_err(|e| JobError::Corrupt {
        path: dir.plan_path(),
        why: format!("cannot write the settings: {e}"),
    })?;
    let on_progress = tree_progress(progress);
    sizing.check_space(args, dir)?;
    if settings.tiled {
        sizing.check_floor()?;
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
            sizing.tile_points,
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
        quant: quant_params_for(plan.offset, plan.points_bbox, means.iter().copied()),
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
