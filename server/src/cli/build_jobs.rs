//! `cas-server build` as subtree jobs (`sp::jobs`): the whole build in one command
//! (`--subtree-points`, resumable with `--work-dir`), or one step of it (`--plan`,
//! `--subtree K`, `--assemble`) for a scheduler that spreads the subtrees over machines.

use std::path::{Path, PathBuf};
use std::time::{Instant, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::build::{
    BuildArgs, BuildOptions, PhaseTime, PipelineError, describe, finish_archive, tree_progress,
    up_from_inputs,
};
use super::progress::PhaseProgress;
use crate::import::import_paths;
use crate::sp::jobs::{self, JobError, Plan, WorkDir};
use crate::sp::quant_params_from;

/// Points per subtree job when only `--work-dir` is given: a subtree job then holds about
/// 100 MB.
pub const DEFAULT_SUBTREE_POINTS: usize = 1 << 20;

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
}

fn settings_of(
    args: &BuildArgs,
    opts: &BuildOptions,
    subtree_points: usize,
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
    let subtree_points = args.subtree_points.unwrap_or(DEFAULT_SUBTREE_POINTS);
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
        let settings = settings_of(args, &opts, subtree_points)?;
        let plan = make_plan(args, &opts, &settings, &dir, progress, &mut Vec::new())?;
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
    let settings = settings_of(args, &opts, subtree_points)?;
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
        Err(JobError::NoPlan(_)) => make_plan(args, &opts, &settings, &dir, progress, &mut times)?,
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
    times.push(PhaseTime {
        phase: "subtree jobs",
        secs: started.elapsed().as_secs_f64(),
    });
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
    dir: &WorkDir,
    progress: &dyn PhaseProgress,
    times: &mut Vec<PhaseTime>,
) -> Result<Plan, PipelineError> {
    let started = Instant::now();
    progress.begin("import + normals", None);
    let mut cloud = import_paths(&args.inputs, &opts.import)?;
    progress.end();
    times.push(PhaseTime {
        phase: "import + normals",
        secs: started.elapsed().as_secs_f64(),
    });
    if !opts.params.color {
        cloud.colors = None;
    }
    let started = Instant::now();
    let text = serde_json::to_string(settings).map_err(|e| JobError::Corrupt {
        path: dir.plan_path(),
        why: format!("cannot write the settings: {e}"),
    })?;
    let on_progress = tree_progress(progress);
    let plan = jobs::plan(
        &cloud,
        &opts.params,
        settings.subtree_points,
        text,
        dir,
        &on_progress,
    )?;
    progress.end();
    times.push(PhaseTime {
        phase: "plan",
        secs: started.elapsed().as_secs_f64(),
    });
    Ok(plan)
}

fn assemble(
    dir: &WorkDir,
    plan: &Plan,
    settings: &Settings,
    opts: &BuildOptions,
    output: &Path,
    progress: &dyn PhaseProgress,
    mut times: Vec<PhaseTime>,
) -> Result<super::build::BuildSummary, PipelineError> {
    let started = Instant::now();
    let on_progress = tree_progress(progress);
    let tree = jobs::assemble(dir, plan, &on_progress)?;
    progress.end();
    times.push(PhaseTime {
        phase: "assemble",
        secs: started.elapsed().as_secs_f64(),
    });
    let quant = quant_params_from(plan.offset, plan.points_bbox, &tree);
    let up = settings.z_up.then_some(cas_protocol::msg::UpAxisHint::Z);
    // The archive's settings are the plan's, whatever this step was given.
    let opts = BuildOptions {
        params: crate::sp::BuildParams {
            leaf_size: plan.leaf_size as usize,
            codebook_sizes: settings.codebook_sizes,
            color: settings.color,
            beta: plan.beta,
            ..opts.params.clone()
        },
        point_map: settings.point_map,
        ..opts.clone()
    };
    finish_archive(tree, quant, None, up, &opts, output, progress, times)
}
