//! Step 1: the top of the tree, and one partition file per subtree job.

use super::*;

/// Step 1: splits the top of `cloud`'s tree down to nodes of at most `subtree_points`
/// points, writes their partitions and then the plan into `dir`, and returns the plan.
pub fn plan(
    cloud: &PointCloud,
    params: &BuildParams,
    subtree_points: usize,
    settings: String,
    dir: &WorkDir,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<Plan, JobError> {
    check_input(cloud)?;
    let colors = cloud.colors.as_deref().filter(|_| params.color);
    let input = PlanInput {
        recs: point_recs(&cloud.positions),
        offset: cloud.offset,
        points_bbox: crate::sp::points_bbox(&cloud.positions),
        has_normals: !cloud.normals.is_empty(),
        has_color: colors.is_some(),
    };
    let mut feed = |sink: &mut dyn FnMut(PointRecord) -> Result<(), JobError>, _last: bool| {
        for (i, &pos) in cloud.positions.iter().enumerate() {
            sink(PointRecord {
                pos,
                normal: cloud.normals.get(i).copied().unwrap_or([0.0; 3]),
                color: colors.and_then(|c| c.get(i)).copied().unwrap_or([0; 3]),
                index: i as u32,
                slot: 0,
            })?;
        }
        Ok(())
    };
    plan_streamed(
        input,
        &mut feed,
        params,
        subtree_points,
        settings,
        dir,
        progress,
    )
}

/// What the plan step needs of an input held or streamed: every position, in input order.
pub(crate) struct PlanInput {
    /// One record per input point, `recs[i].index == i`.
    pub recs: Vec<PointRec>,
    pub offset: [f64; 3],
    pub points_bbox: [[f32; 3]; 2],
    pub has_normals: bool,
    pub has_color: bool,
}

/// Calls its sink once for every input point (in any order), and may be called again.
/// Its second argument says the call is the last, so a feed reading files may remove each
/// once it is read.
pub(crate) type PointFeed<'a> = dyn FnMut(&mut dyn FnMut(PointRecord) -> Result<(), JobError>, bool) -> Result<(), JobError>
    + 'a;

/// Partition files open at once while the input streams by; more subtrees take more passes.
const OPEN_PARTITIONS_MAX: usize = 512;

/// [`plan`] for an input that is not held: the positions in `input`, every point's other
/// attributes from `feed`.
pub(crate) fn plan_streamed(
    input: PlanInput,
    feed: &mut PointFeed,
    params: &BuildParams,
    subtree_points: usize,
    settings: String,
    dir: &WorkDir,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<Plan, JobError> {
    params.validate()?;
    if params.hierarchy != Hierarchy::TwoMeans {
        return Err(JobError::Unsupported(
            "subtree jobs build the 2-means hierarchy only (--hierarchy octree builds in one piece)",
        ));
    }
    if params.pca != PcaMode::Separate {
        return Err(JobError::Unsupported(
            "subtree jobs build separate Gaussians only (--pca needs the whole input at once)",
        ));
    }
    if subtree_points < MIN_SUBTREE_POINTS {
        return Err(JobError::SubtreePoints(subtree_points));
    }
    // Results of an earlier plan must not be taken for this one's.
    dir.clear()?;
    std::fs::create_dir_all(dir.root()).map_err(|source| JobError::Io {
        path: dir.root().to_path_buf(),
        source,
    })?;
    let PlanInput {
        mut recs,
        offset,
        points_bbox,
        has_normals,
        has_color,
    } = input;
    let n = recs.len();
    let sigma_floor = sigma_p_floor_by(&recs, |r| r.pos);
    let ctx = SplitContext::new(
        sigma_floor,
        params,
        Reporter::new(BuildPhase::Split, n as u64, progress),
        subtree_points,
    );
    let mut top = Vec::new();
    // The cell is the octree's; the 2-means split does not read it.
    let cell = Cell::bounding_cube(&points_bbox);
    build_subtree(&mut recs, 0, 0, cell, &ctx, &mut top)?;
    let subtrees = leaves_of(&top);

    // Where each input point went: its place in the split order.
    let mut place = vec![0u32; n];
    for (at, r) in recs.iter().enumerate() {
        place[r.index as usize] = at as u32;
    }
    drop(recs);
    let starts: Vec<u32> = subtrees.iter().map(|s| s.start).collect();
    let groups: Vec<Vec<usize>> = (0..subtrees.len())
        .collect::<Vec<_>>()
        .chunks(OPEN_PARTITIONS_MAX)
        .map(<[usize]>::to_vec)
        .collect();
    for (g, group) in groups.iter().enumerate() {
        let (first, last) = (group[0], group[group.len() - 1]);
        let mut writers = group
            .iter()
            .map(|&k| RecordWriter::create(&dir.partition_path(k), PARTITION_MAGIC))
            .collect::<Result<Vec<_>, _>>()?;
        let mut route = |mut record: PointRecord| {
            let at =
                place
                    .get(record.index as usize)
                    .copied()
                    .ok_or_else(|| JobError::Corrupt {
                        path: dir.root().to_path_buf(),
                        why: format!("the input gave point {} of {n}", record.index),
                    })?;
            let k = starts.partition_point(|&s| s <= at) - 1;
            if (first..=last).contains(&k) {
                record.slot = at - starts[k];
                writers[k - first].push(&record)?;
            }
            Ok(())
        };
        feed(&mut route, g + 1 == groups.len())?;
        for (w, &k) in writers.into_iter().zip(group) {
            let written = w.finish()?;
            if written != u64::from(subtrees[k].count) {
                return Err(JobError::Corrupt {
                    path: dir.partition_path(k),
                    why: format!(
                        "the input gave {written} points for a subtree of {}",
                        subtrees[k].count
                    ),
                });
            }
        }
    }
    let plan = Plan {
        leaf_size: params.leaf_size as u32,
        beta: params.beta,
        has_color: has_color && params.color,
        has_normals,
        sigma_p_floor: sigma_floor,
        input_points: n as u64,
        offset,
        points_bbox,
        top: top.iter().map(from_preorder).collect(),
        subtrees,
        settings,
    };
    // Written last: a plan file means every partition is in place.
    write_value(&dir.plan_path(), FileKind::Plan, &plan)?;
    tracing::info!(
        subtrees = plan.subtrees.len(),
        largest = plan.subtrees.iter().map(|s| s.count).max().unwrap_or(0),
        top_nodes = plan.top.len(),
        "planned"
    );
    Ok(plan)
}

/// The leaves of a preorder tree, in order, with their depths.
fn leaves_of(top: &[PreorderNode]) -> Vec<SubtreeSpec> {
    let mut out = Vec::new();
    let mut stack = vec![(0usize, 0u32)];
    while let Some((i, depth)) = stack.pop() {
        let Some(node) = top.get(i) else { continue };
        if node.right == 0 {
            out.push(SubtreeSpec {
                top_node: i as u32,
                start: node.start,
                count: node.count,
                depth,
            });
        } else {
            // Right pushed first so the left subtree comes out first.
            stack.push((i + node.right as usize, depth + 1));
            stack.push((i + 1, depth + 1));
        }
    }
    out
}
