//! Step 3: the subtrees joined into the whole tree, one in memory at a time.

use super::*;

/// The assembled tree without its nodes in memory: the topology, and each node's Gaussians
/// in files of the work folder (one per subtree) and here (the top's), read back in preorder
/// by [`Assembled::for_each_preorder`].
pub struct Assembled {
    /// Breadth-first topology and point order; `nodes` is empty.
    pub topology: SpTree,
    /// For each breadth-first index, the preorder one.
    bfs_to_preorder: Vec<u32>,
    /// The preorder sequence: a top node, or a whole subtree's nodes.
    pieces: Vec<Piece>,
    top_nodes: Vec<Option<SpNode>>,
    dir: WorkDir,
}

#[derive(Clone, Copy, Debug)]
enum Piece {
    Top(u32),
    /// Subtree `k`, of `nodes` nodes.
    Subtree {
        k: u32,
        nodes: u32,
    },
}

impl Assembled {
    pub fn len(&self) -> usize {
        self.bfs_to_preorder.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bfs_to_preorder.is_empty()
    }

    /// Calls `f` with every node in preorder, a run at a time (one subtree's nodes in
    /// memory at once).
    pub fn for_each_run(&self, f: &mut dyn FnMut(&[SpNode])) -> Result<(), JobError> {
        for piece in &self.pieces {
            match *piece {
                Piece::Top(i) => {
                    if let Some(Some(node)) = self.top_nodes.get(i as usize) {
                        f(std::slice::from_ref(node));
                    }
                }
                Piece::Subtree { k, nodes: expected } => {
                    let path = self.dir.nodes_path(k as usize);
                    let nodes: Vec<SpNode> =
                        read_value(&path, FileKind::Nodes)?.ok_or(JobError::Corrupt {
                            path: path.clone(),
                            why: "node file missing (run the assembly again)".into(),
                        })?;
                    if nodes.len() != expected as usize {
                        return Err(JobError::Corrupt {
                            path,
                            why: format!("{} nodes where the subtree has {expected}", nodes.len()),
                        });
                    }
                    f(&nodes);
                }
            }
        }
        Ok(())
    }

    /// Calls `f` with every node in preorder.
    pub fn for_each_preorder(&self, f: &mut dyn FnMut(&SpNode)) -> Result<(), JobError> {
        self.for_each_run(&mut |run| run.iter().for_each(&mut *f))
    }

    /// `values` (one per node, in preorder) in breadth-first order.
    pub fn to_breadth_first<T: Copy>(&self, mut values: Vec<T>) -> Vec<T> {
        gather_in_place(&mut values, &self.bfs_to_preorder);
        values
    }

    /// Fixed-size `records` (one per node, in preorder) in breadth-first order; `None` when
    /// there is not one record per node.
    pub fn records_to_breadth_first(&self, records: &[u8], record_len: usize) -> Option<Vec<u8>> {
        if records.len() != self.len() * record_len {
            return None;
        }
        let mut out = Vec::with_capacity(records.len());
        for &from in &self.bfs_to_preorder {
            let at = from as usize * record_len;
            out.extend_from_slice(records.get(at..at + record_len)?);
        }
        Some(out)
    }

    /// The whole tree, nodes in memory.
    pub fn into_tree(self) -> Result<SpTree, JobError> {
        let mut nodes = Vec::with_capacity(self.len());
        self.for_each_preorder(&mut |n| nodes.push(*n))?;
        let nodes = self.to_breadth_first(nodes);
        Ok(SpTree {
            nodes,
            ..self.topology
        })
    }
}

/// Step 3: the whole tree from the plan and every subtree's result in `dir`.
pub fn assemble(
    dir: &WorkDir,
    plan: &Plan,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<SpTree, JobError> {
    assemble_streamed(dir, plan, progress)?.into_tree()
}

fn read_split(dir: &WorkDir, plan: &Plan, k: usize) -> Result<SubtreeSplit, JobError> {
    let path = dir.split_path(k);
    let split: SubtreeSplit =
        read_value(&path, FileKind::Split)?.ok_or(JobError::Unfinished(vec![k]))?;
    if split.order.len() != plan.subtrees[k].count as usize {
        return Err(JobError::Corrupt {
            path,
            why: "its point count differs from the plan's".into(),
        });
    }
    Ok(split)
}

/// [`assemble`] holding one subtree at a time: the nodes stay in files of `dir` (removed
/// with its other work files).
pub fn assemble_streamed(
    dir: &WorkDir,
    plan: &Plan,
    progress: &(dyn Fn(BuildProgress) + Sync),
) -> Result<Assembled, JobError> {
    let unfinished: Vec<usize> = (0..plan.subtrees.len())
        .filter(|&k| !dir.split_path(k).exists())
        .collect();
    if !unfinished.is_empty() {
        return Err(JobError::Unfinished(unfinished));
    }
    let mut votes = Vec::new();
    let mut total_nodes = 0u64;
    for k in 0..plan.subtrees.len() {
        let split = read_split(dir, plan, k)?;
        votes.extend_from_slice(&split.votes);
        total_nodes += split.preorder.len() as u64;
    }
    let limit = sparse_limit(votes);

    let top: Vec<PreorderNode> = plan.top.iter().map(to_preorder).collect();
    let ancestors = ancestors_of(&top, &plan.subtrees);
    let params = params_of(plan);
    let reporter = Reporter::new(BuildPhase::Statistics, total_nodes, progress);
    let mut first: Vec<FirstPass> = vec![FirstPass::default(); top.len()];
    let mut preorders = Vec::with_capacity(plan.subtrees.len());
    let mut point_order = Vec::with_capacity(plan.input_points as usize);
    for (k, (spec, ancestors)) in plan.subtrees.iter().zip(&ancestors).enumerate() {
        let split = read_split(dir, plan, k)?;
        let points = read_partition(dir, plan, k)?;
        check_order(dir, &split.order, points.len(), k)?;
        let mut recs = local_recs(&points, &split.order);
        let mut preorder: Vec<PreorderNode> = split.preorder.iter().map(to_preorder).collect();
        check_preorder(dir, &preorder, points.len(), k)?;
        if let Some(limit) = limit {
            let ctx = SplitContext::new(
                plan.sigma_p_floor,
                &params,
                Reporter::new(BuildPhase::Split, 0, &|_| {}),
                0,
            );
            preorder = regrow_sparse(&mut recs, &preorder, spec.depth, limit, &ctx)?;
        }
        let normals: Vec<[f32; 3]> = if plan.has_normals {
            points.iter().map(|p| p.normal).collect()
        } else {
            Vec::new()
        };
        let colors: Option<Vec<[u8; 3]>> = plan
            .has_color
            .then(|| points.iter().map(|p| p.color).collect());
        let stats = StatsContext {
            normals: &normals,
            colors: colors.as_deref(),
            sigma_p_floor: plan.sigma_p_floor,
            beta: plan.beta,
        };
        let nodes = preorder_stats(&preorder, &recs, &stats, &reporter);
        write_value(&dir.nodes_path(k), FileKind::Nodes, &nodes)?;
        for r in &recs {
            let p = &points[r.index as usize];
            let normal = unit_normal(&normals, r.index);
            let color = plan.has_color.then_some(p.color);
            for &a in ancestors {
                first[a as usize].add(p.pos, normal, color);
            }
        }
        point_order.extend(recs.iter().map(|r| points[r.index as usize].index));
        let order: Vec<u32> = recs.iter().map(|r| r.index).collect();
        write_value(&dir.order_path(k), FileKind::Order, &order)?;
        preorders.push(preorder);
    }

    // The second sweep of the top nodes: normals about each one's mean normal.
    let mut normal_passes: Vec<NormalPass> = first.iter().map(FirstPass::normal_pass).collect();
    if plan.has_normals && top.len() > 1 {
        for (k, ancestors) in ancestors.iter().enumerate() {
            let points = read_partition(dir, plan, k)?;
            let path = dir.order_path(k);
            let order: Vec<u32> = read_value(&path, FileKind::Order)?.ok_or(JobError::Corrupt {
                path,
                why: "order file missing (run the assembly again)".into(),
            })?;
            check_order(dir, &order, points.len(), k)?;
            for &i in &order {
                let n = points[i as usize].normal;
                if let Some(n) = unit_normal(std::slice::from_ref(&n), 0) {
                    for &a in ancestors {
                        normal_passes[a as usize].add(n);
                    }
                }
            }
        }
    }
    let top_nodes: Vec<Option<SpNode>> = top
        .iter()
        .zip(first.iter().zip(&normal_passes))
        .map(|(node, (f, np))| {
            (node.right != 0).then(|| f.finish(np, plan.has_color, plan.sigma_p_floor, plan.beta))
        })
        .collect();

    let (preorder, pieces) = splice(&top, &plan.subtrees, preorders);
    let (topology, bfs_to_preorder) = crate::sp::build::breadth_first_topology(&preorder);
    Ok(Assembled {
        topology: SpTree {
            point_order,
            ..topology
        },
        bfs_to_preorder,
        pieces,
        top_nodes,
        dir: dir.clone(),
    })
}

/// For each subtree, its ancestors among the top's inner nodes (root first).
fn ancestors_of(top: &[PreorderNode], subtrees: &[SubtreeSpec]) -> Vec<Vec<u32>> {
    let mut path_to = vec![Vec::new(); top.len()];
    let mut stack = vec![(0usize, Vec::<u32>::new())];
    while let Some((i, path)) = stack.pop() {
        let Some(node) = top.get(i) else { continue };
        if node.right != 0 {
            let mut inner = path.clone();
            inner.push(i as u32);
            stack.push((i + node.right as usize, inner.clone()));
            stack.push((i + 1, inner));
        }
        path_to[i] = path;
    }
    subtrees
        .iter()
        .map(|s| {
            path_to
                .get(s.top_node as usize)
                .cloned()
                .unwrap_or_default()
        })
        .collect()
}

/// The whole tree in preorder: the top's inner nodes with each leaf replaced by its subtree
/// (point ranges moved to the subtree's place in the final order), and the pieces it is made
/// of in order.
fn splice(
    top: &[PreorderNode],
    subtrees: &[SubtreeSpec],
    preorders: Vec<Vec<PreorderNode>>,
) -> (Vec<PreorderNode>, Vec<Piece>) {
    let total: usize = top.len() + preorders.iter().map(Vec::len).sum::<usize>();
    let mut out = Vec::with_capacity(total);
    let mut pieces = Vec::new();
    let mut by_top_node = std::collections::HashMap::new();
    for (k, (spec, preorder)) in subtrees.iter().zip(preorders).enumerate() {
        by_top_node.insert(spec.top_node as usize, (k, spec.start, preorder));
    }
    // Explicit stack of (top index, slot in `out` whose `right` to set after its left child).
    enum Step {
        Visit(usize),
        Right { parent: usize, next: usize },
    }
    let mut steps = vec![Step::Visit(0)];
    while let Some(step) = steps.pop() {
        match step {
            Step::Visit(i) => {
                let node = top[i];
                if node.right == 0 {
                    if let Some((k, start, preorder)) = by_top_node.remove(&i) {
                        out.extend(preorder.iter().map(|p| PreorderNode {
                            start: p.start + start,
                            ..*p
                        }));
                        pieces.push(Piece::Subtree {
                            k: k as u32,
                            nodes: preorder.len() as u32,
                        });
                    }
                    continue;
                }
                let me = out.len();
                out.push(PreorderNode { right: 0, ..node });
                pieces.push(Piece::Top(i as u32));
                steps.push(Step::Right {
                    parent: me,
                    next: i + node.right as usize,
                });
                steps.push(Step::Visit(i + 1));
            }
            Step::Right { parent, next } => {
                out[parent].right = (out.len() - parent) as u32;
                steps.push(Step::Visit(next));
            }
        }
    }
    (out, pieces)
}

fn check_order(dir: &WorkDir, order: &[u32], n: usize, k: usize) -> Result<(), JobError> {
    let mut seen = vec![false; n];
    for &i in order {
        match seen.get_mut(i as usize) {
            Some(s) if !*s => *s = true,
            _ => {
                return Err(JobError::Corrupt {
                    path: dir.split_path(k),
                    why: "its point order is not a permutation of the partition".into(),
                });
            }
        }
    }
    Ok(())
}

/// A subtree result's node ranges stay inside its points and its links inside the subtree.
fn check_preorder(
    dir: &WorkDir,
    preorder: &[PreorderNode],
    n: usize,
    k: usize,
) -> Result<(), JobError> {
    let bad = preorder.is_empty()
        || preorder
            .first()
            .is_some_and(|r| r.start != 0 || r.count as usize != n)
        || preorder.iter().enumerate().any(|(i, p)| {
            (p.start as u64 + p.count as u64) > n as u64
                || p.count == 0
                || (p.right != 0 && (p.right < 2 || i + p.right as usize >= preorder.len()))
        });
    if bad {
        return Err(JobError::Corrupt {
            path: dir.split_path(k),
            why: "its node ranges do not fit its partition".into(),
        });
    }
    Ok(())
}
