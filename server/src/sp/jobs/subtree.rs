//! Step 2: one subtree job.

use super::*;

/// Whether subtree `k`'s job has finished (its result is in place and reads back).
pub fn is_split(dir: &WorkDir, k: usize) -> bool {
    matches!(
        read_value::<SubtreeSplit>(&dir.split_path(k), FileKind::Split),
        Ok(Some(_))
    )
}

/// Step 2: splits subtree `k` of the plan in `dir` and writes its result there.
pub fn split_subtree(
    dir: &WorkDir,
    plan: &Plan,
    k: usize,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<(), JobError> {
    let spec = spec(plan, k)?;
    let points = read_partition(dir, plan, k)?;
    let mut recs = local_recs(
        &points,
        (0..points.len() as u32).collect::<Vec<_>>().as_slice(),
    );
    let params = params_of(plan);
    let ctx = SplitContext::new(
        plan.sigma_p_floor,
        &params,
        Reporter::new(BuildPhase::Split, points.len() as u64, progress),
        0,
    );
    let mut preorder = Vec::new();
    let positions: Vec<[f32; 3]> = points.iter().map(|p| p.pos).collect();
    build_subtree(
        &mut recs,
        0,
        spec.depth,
        Cell::bounding_cube(&positions),
        &ctx,
        &mut preorder,
    )?;
    let split = SubtreeSplit {
        votes: leaf_votes(&preorder, &recs),
        order: recs.iter().map(|r| r.index).collect(),
        preorder: preorder.iter().map(from_preorder).collect(),
    };
    write_value(&dir.split_path(k), FileKind::Split, &split)
}
