//! How large the pieces of a job build are: the memory limit (given, or a share of this
//! machine's memory for a scan that an in-memory build would not fit), and from it the
//! points per tile and per subtree; the checks made before a build starts.

use super::build::BuildArgs;
use crate::import::tiled;
use crate::sp::jobs::{self, JobError, WorkDir};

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
/// Work-folder bytes per input point at the most: tiles (a record each, plus halo copies)
/// are removed as the partitions (a record each) are written, then the subtrees' nodes.
const WORK_BYTES_PER_POINT: u64 = 48;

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

fn too_large(points: u64) -> bool {
    points.saturating_mul(IN_MEMORY_BYTES_PER_POINT) > default_memory_limit()
}

/// Whether `args`' inputs are scans that an in-memory build would not fit (then `build` runs
/// out of core by itself).
pub fn too_large_for_memory(args: &BuildArgs) -> bool {
    tiled::can_tile(&args.inputs) && tiled::header_points(&args.inputs).is_ok_and(too_large)
}

/// The sizes of one job build.
#[derive(Clone, Debug)]
pub struct Sizing {
    pub limit: Option<u64>,
    /// Imported in tiles (a limit, and inputs that can be tiled).
    pub tiled: bool,
    /// The points the inputs' headers claim, where they are scans that can be tiled.
    pub header_points: Option<u64>,
    pub subtree_points: usize,
    pub tile_points: usize,
}

impl Sizing {
    pub fn of(args: &BuildArgs) -> Result<Self, crate::import::ImportError> {
        let can_tile = tiled::can_tile(&args.inputs);
        let header = can_tile.then(|| tiled::header_points(&args.inputs));
        let header_ok = header.as_ref().and_then(|h| h.as_ref().ok().copied());
        // A memory limit, given or (for a scan too large for memory) the default, sizes the
        // tiles and subtrees.
        let limit = args
            .memory_limit
            .or_else(|| header_ok.is_some_and(too_large).then(default_memory_limit));
        let tiled = limit.is_some() && can_tile;
        let header_points = if tiled {
            header.transpose()?
        } else {
            header_ok
        };
        // The plan and the assembly hold about PLAN_BYTES_PER_POINT for every input point
        // whatever the limit; a subtree gets what is left.
        let floor_points = if tiled { header_points.unwrap_or(0) } else { 0 };
        let subtree_points = match (args.subtree_points, limit) {
            (Some(n), _) => n,
            (None, Some(limit)) => {
                let spare = limit.saturating_sub(floor_points.saturating_mul(PLAN_BYTES_PER_POINT));
                ((spare / SUBTREE_BYTES_PER_POINT) as usize)
                    .clamp(jobs::MIN_SUBTREE_POINTS, DEFAULT_SUBTREE_POINTS * 16)
            }
            (None, None) => DEFAULT_SUBTREE_POINTS,
        };
        Ok(Self {
            limit,
            tiled,
            header_points,
            subtree_points,
            tile_points: limit.map_or(usize::MAX, |l| (l / TILE_BYTES_PER_POINT) as usize),
        })
    }

    /// Refuses a limit below what the plan step holds whatever the limit.
    pub fn check_floor(&self) -> Result<(), JobError> {
        match (self.limit, self.header_points) {
            (Some(limit), Some(points)) if points.saturating_mul(PLAN_BYTES_PER_POINT) > limit => {
                Err(JobError::MemoryLimit {
                    limit,
                    points,
                    need: points * PLAN_BYTES_PER_POINT,
                })
            }
            _ => Ok(()),
        }
    }

    /// Refuses to start a build whose work files would not fit where they go.
    pub fn check_space(&self, args: &BuildArgs, dir: &WorkDir) -> Result<(), JobError> {
        let points = match self.header_points {
            Some(points) => points,
            None if tiled::can_tile(&args.inputs) => 0,
            // Other formats are read whole first; their files' size bounds their points.
            None => args
                .inputs
                .iter()
                .filter_map(|p| std::fs::metadata(p).ok())
                .map(|m| m.len() / 12)
                .sum(),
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
}
