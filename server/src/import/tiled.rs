//! Importing LAS/LAZ/COPC scans too large to hold (`cas-server build --memory-limit`): the
//! files are read in batches, twice. The first pass finds what the in-memory importer decides
//! from the whole cloud (the offset, each file's colour scale and orientation rule) and a
//! sample of where the points lie; the second converts every point as the in-memory importer
//! does and appends it to the file of its tile (a grid over x and y sized so that a tile fits
//! the memory limit) and, within a halo of the tile's edge, to its neighbours' halo files.
//! Each tile's normals are then estimated and oriented from the tile and its halo alone.
//!
//! Approximate where the in-memory importer is exact: a point whose k nearest neighbours
//! reach past the halo gets a normal from the neighbours inside it, and orientation spreads
//! within a tile and its halo only. Only upward-oriented scans (georeferenced or flat, as
//! airborne LIDAR is) can be tiled; an object scan's normals point out of the whole model.

use std::path::{Path, PathBuf};

use super::las::{self, SHAPE_SAMPLE, color_to_u8, is_flat};
use super::{Format, ImportError, ImportOptions};
use crate::normals::{Orientation, Segment, fill_normals};
use crate::sp::PointRec;
use crate::sp::jobs::records::{PointRecord, RecordWriter, for_each_record, read_records};
use crate::sp::jobs::{JobError, PlanInput};

const OWN_MAGIC: &[u8; 8] = b"CASTOWN\0";
const HALO_MAGIC: &[u8; 8] = b"CASTHAL\0";
const TILE_MAGIC: &[u8; 8] = b"CASTILE\0";
/// Points of the first pass's sample of where points lie (for sizing the tiles).
const PLACEMENT_SAMPLE: u64 = 1 << 20;
/// The grid's tiles stay this far below the limit on the sample's densest tile.
const TILE_FILL: f64 = 0.7;
/// At most this many tiles (two files each are open during the second pass).
pub const MAX_TILES: usize = 4096;
/// Halo width in units of the mean point spacing over the x-y extent: k = 16 neighbours of
/// an evenly sampled surface lie within about 2.3 spacings.
const HALO_SPACINGS: f64 = 8.0;
/// Neutral colour for points of a file without colour among files with it (as in `raw`).
const NEUTRAL_GREY: [u8; 3] = [128, 128, 128];

/// A scan imported into tiles in a folder.
#[derive(Clone, Debug)]
pub struct TiledScan {
    pub dir: PathBuf,
    pub tiles: usize,
    pub grid: [usize; 2],
    pub points: u64,
    pub offset: [f64; 3],
    pub points_bbox: [[f32; 3]; 2],
    pub has_color: bool,
    pub has_normals: bool,
    /// Points copied into a neighbour's halo (counted once per copy).
    pub halo_copies: u64,
    pub halo_width: f32,
}

/// Whether every input is a format this importer streams.
pub fn can_tile(paths: &[PathBuf]) -> bool {
    !paths.is_empty()
        && paths
            .iter()
            .all(|p| matches!(Format::from_path(p), Ok(Format::Las)))
}

/// Points the inputs' headers claim (LAS, LAZ and COPC only).
pub fn header_points(paths: &[PathBuf]) -> Result<u64, ImportError> {
    paths.iter().map(|p| las::header_points(p)).sum()
}

/// First-pass findings for one file.
struct FileScan {
    points: u64,
    has_color: bool,
    max_channel: u16,
}

/// Imports `paths` into tiles of about `tile_points` points under `dir` (created), with the
/// normals of `opts`.
pub fn import_tiled(
    paths: &[PathBuf],
    opts: &ImportOptions,
    tile_points: usize,
    dir: &Path,
    progress: &dyn Fn(&str, u64, u64),
) -> Result<TiledScan, ImportError> {
    let first_path = paths.first().ok_or(ImportError::NoInput)?;
    let io = |path: &Path, source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let per_file: Vec<u64> = paths
        .iter()
        .map(|p| las::header_points(p))
        .collect::<Result<_, _>>()?;
    let claimed: u64 = per_file.iter().sum();
    if claimed > u64::from(u32::MAX) {
        return Err(super::text::malformed(
            first_path,
            format!("{claimed} points is more than 2^32 - 1"),
        ));
    }

    // Pass 1: extent, colour scale, orientation rule, a sample of placements.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut files = Vec::new();
    let mut sample_xy: Vec<[f64; 2]> = Vec::new();
    let sample_step = (claimed / PLACEMENT_SAMPLE).max(1);
    let mut seen = 0u64;
    for (path, &total) in paths.iter().zip(&per_file) {
        let shape_step = (total as usize / SHAPE_SAMPLE).max(1);
        let mut shape = Vec::new();
        let mut at = 0usize;
        let mut max_channel = 0u16;
        let info = las::read_batches(path, |positions, colors| {
            for p in positions {
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(not_streamable(path, "it has non-finite coordinates"));
                }
                if p.iter()
                    .any(|&c| c != 0.0 && c.abs() < f64::from(f32::MIN_POSITIVE))
                {
                    return Err(super::text::malformed(
                        path,
                        format!(
                            "point {at} has the coordinates {p:?}, below any real value: the \
                             header probably does not describe the data"
                        ),
                    ));
                }
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
                if at.is_multiple_of(shape_step) {
                    shape.push(*p);
                }
                if seen.is_multiple_of(sample_step) {
                    sample_xy.push([p[0], p[1]]);
                }
                at += 1;
                seen += 1;
            }
            max_channel = colors.iter().flatten().copied().fold(max_channel, u16::max);
            progress("import: scan", seen, claimed);
            Ok(())
        })?;
        let up = info.has_crs || is_flat(&shape);
        if !up {
            return Err(not_streamable(
                path,
                "it is an object scan (normals oriented out of the whole model), not a flat or \
                 georeferenced one",
            ));
        }
        files.push(FileScan {
            points: info.total,
            has_color: info.has_color,
            max_channel,
        });
    }
    let n: u64 = files.iter().map(|f| f.points).sum();
    if n == 0 {
        return Err(super::text::malformed(
            first_path,
            "no points with finite coordinates in the input",
        ));
    }
    let offset = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let any_color = files.iter().any(|f| f.has_color);

    // The grid: square-ish tiles over the local x-y box, refined until the sample's densest
    // tile fits.
    let local_lo = [0, 1].map(|k| ((lo[k] - offset[k]) as f32) as f64);
    let local_hi = [0, 1].map(|k| ((hi[k] - offset[k]) as f32) as f64);
    let extent = [0, 1].map(|k| (local_hi[k] - local_lo[k]).max(1e-9));
    let per_sample = n as f64 / sample_xy.len().max(1) as f64;
    let mut tiles_wanted = (n as f64 / tile_points as f64).ceil().max(1.0);
    let grid = loop {
        let nx = ((tiles_wanted * extent[0] / extent[1]).sqrt().round() as usize).max(1);
        let ny = (tiles_wanted / nx as f64).ceil().max(1.0) as usize;
        let mut counts = vec![0u64; nx * ny];
        for p in &sample_xy {
            let t = tile_of(
                [(p[0] - offset[0]) as f32, (p[1] - offset[1]) as f32],
                local_lo,
                extent,
                [nx, ny],
            );
            counts[t] += 1;
        }
        let densest = counts.iter().copied().max().unwrap_or(0) as f64 * per_sample;
        if densest <= TILE_FILL * tile_points as f64 || nx * ny >= MAX_TILES {
            break [nx, ny];
        }
        tiles_wanted *= (densest / (TILE_FILL * tile_points as f64)).max(1.1);
    };
    let tiles = grid[0] * grid[1];
    let spacing = (extent[0] * extent[1] / n as f64).sqrt();
    let cell = [0, 1].map(|k| extent[k] / grid[k] as f64);
    let halo = (HALO_SPACINGS * spacing).min(0.5 * cell[0].min(cell[1])) as f32;

    // Pass 2: every point converted and appended to its tile, and to neighbours' halos.
    let open = |magic, name: &str| {
        (0..tiles)
            .map(|t| {
                RecordWriter::create(&dir.join(format!("{name}-{t:05}.bin")), magic)
                    .map_err(job_error)
            })
            .collect::<Result<Vec<_>, _>>()
    };
    let mut own = open(OWN_MAGIC, "own")?;
    let mut halos = open(HALO_MAGIC, "halo")?;
    let mut bbox = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
    let mut index = 0u32;
    let mut halo_copies = 0u64;
    for (path, file) in paths.iter().zip(&files) {
        let to_u8 = color_to_u8(file.max_channel);
        let mut written = 0u64;
        las::read_batches(path, |positions, colors| {
            for (i, p) in positions.iter().enumerate() {
                let pos = [0, 1, 2].map(|k| (p[k] - offset[k]) as f32);
                for k in 0..3 {
                    bbox[0][k] = bbox[0][k].min(pos[k]);
                    bbox[1][k] = bbox[1][k].max(pos[k]);
                }
                let color = match colors.get(i) {
                    Some(c) => c.map(&to_u8),
                    None if any_color => NEUTRAL_GREY,
                    None => [0; 3],
                };
                let record = PointRecord {
                    pos,
                    color,
                    index,
                    ..PointRecord::default()
                };
                let t = tile_of([pos[0], pos[1]], local_lo, extent, grid);
                own[t].push(&record).map_err(job_error)?;
                for neighbour in halo_tiles(pos, t, local_lo, cell, grid, halo) {
                    halos[neighbour].push(&record).map_err(job_error)?;
                    halo_copies += 1;
                }
                index += 1;
                written += 1;
            }
            progress("import: tile", u64::from(index), n);
            Ok(())
        })?;
        if written != file.points {
            return Err(super::text::malformed(
                path,
                format!(
                    "{written} points on the second reading, {} on the first",
                    file.points
                ),
            ));
        }
    }
    for w in own.into_iter().chain(halos) {
        w.finish().map_err(job_error)?;
    }

    // Pass 3: each tile's normals from the tile and its halo.
    for t in 0..tiles {
        let own_path = dir.join(format!("own-{t:05}.bin"));
        let halo_path = dir.join(format!("halo-{t:05}.bin"));
        let mut points = read_records(&own_path, OWN_MAGIC).map_err(job_error)?;
        let own_count = points.len();
        points.extend(read_records(&halo_path, HALO_MAGIC).map_err(job_error)?);
        let positions: Vec<[f32; 3]> = points.iter().map(|r| r.pos).collect();
        let mut normals = Vec::new();
        if opts.compute_normals && !positions.is_empty() {
            let segments = [Segment {
                range: 0..positions.len(),
                orientation: Orientation::Up,
            }];
            fill_normals(&positions, &mut normals, None, &segments, opts.k);
        }
        let mut out = RecordWriter::create(&tile_path(dir, t), TILE_MAGIC).map_err(job_error)?;
        for (i, r) in points.iter().take(own_count).enumerate() {
            out.push(&PointRecord {
                normal: normals.get(i).copied().unwrap_or([0.0; 3]),
                ..*r
            })
            .map_err(job_error)?;
        }
        out.finish().map_err(job_error)?;
        let _ = std::fs::remove_file(&own_path);
        let _ = std::fs::remove_file(&halo_path);
        progress("import: normals", t as u64 + 1, tiles as u64);
    }
    Ok(TiledScan {
        dir: dir.to_path_buf(),
        tiles,
        grid,
        points: n,
        offset,
        points_bbox: bbox,
        has_color: any_color,
        has_normals: opts.compute_normals,
        halo_copies,
        halo_width: halo,
    })
}

fn job_error(e: JobError) -> ImportError {
    match e {
        JobError::Io { path, source } => ImportError::Io { path, source },
        JobError::Corrupt { path, why } => ImportError::Malformed { path, message: why },
        other => ImportError::Malformed {
            path: PathBuf::new(),
            message: other.to_string(),
        },
    }
}

fn not_streamable(path: &Path, why: &str) -> ImportError {
    ImportError::Malformed {
        path: path.to_path_buf(),
        message: format!("cannot be imported in tiles: {why}; build it without --memory-limit"),
    }
}

fn tile_path(dir: &Path, t: usize) -> PathBuf {
    dir.join(format!("tile-{t:05}.bin"))
}

fn tile_of(xy: [f32; 2], lo: [f64; 2], extent: [f64; 2], grid: [usize; 2]) -> usize {
    let cell = |k: usize| {
        let f = (f64::from(xy[k]) - lo[k]) / extent[k] * grid[k] as f64;
        (f.max(0.0) as usize).min(grid[k] - 1)
    };
    cell(1) * grid[0] + cell(0)
}

/// The tiles other than `t` whose halo holds `pos`: those within `halo` of it across an edge
/// or a corner.
fn halo_tiles(
    pos: [f32; 3],
    t: usize,
    lo: [f64; 2],
    cell: [f64; 2],
    grid: [usize; 2],
    halo: f32,
) -> impl Iterator<Item = usize> {
    let (ix, iy) = ((t % grid[0]) as i64, (t / grid[0]) as i64);
    let near = |k: usize, i: i64| -> [bool; 2] {
        let edge_lo = lo[k] + i as f64 * cell[k];
        let x = f64::from(pos[k]);
        [
            x - edge_lo < f64::from(halo),
            edge_lo + cell[k] - x < f64::from(halo),
        ]
    };
    let [left, right] = near(0, ix);
    let [below, above] = near(1, iy);
    let dx = [(-1, left), (0, true), (1, right)];
    let dy = [(-1, below), (0, true), (1, above)];
    let mut out = Vec::new();
    for (ddy, oky) in dy {
        for (ddx, okx) in dx {
            let (x, y) = (ix + ddx, iy + ddy);
            if (ddx, ddy) != (0, 0)
                && okx
                && oky
                && (0..grid[0] as i64).contains(&x)
                && (0..grid[1] as i64).contains(&y)
            {
                out.push(y as usize * grid[0] + x as usize);
            }
        }
    }
    out.into_iter()
}

impl TiledScan {
    /// Calls `sink` for every point of every tile (tile by tile); with `remove`, each tile's
    /// file goes once it is read.
    pub fn feed(
        &self,
        sink: &mut dyn FnMut(PointRecord) -> Result<(), JobError>,
        remove: bool,
    ) -> Result<(), JobError> {
        for t in 0..self.tiles {
            let path = tile_path(&self.dir, t);
            for_each_record(&path, TILE_MAGIC, sink)?;
            if remove {
                let _ = std::fs::remove_file(&path);
            }
        }
        Ok(())
    }

    /// The plan step's input: every position in input order (16 bytes a point).
    pub(crate) fn plan_input(&self) -> Result<PlanInput, JobError> {
        let n = self.points as usize;
        let mut recs = vec![
            PointRec {
                pos: [0.0; 3],
                index: u32::MAX,
            };
            n
        ];
        self.feed(
            &mut |r| match recs.get_mut(r.index as usize) {
                Some(slot) if slot.index == u32::MAX => {
                    *slot = PointRec {
                        pos: r.pos,
                        index: r.index,
                    };
                    Ok(())
                }
                _ => Err(JobError::Corrupt {
                    path: self.dir.clone(),
                    why: format!("tile point {} is out of range or given twice", r.index),
                }),
            },
            false,
        )?;
        if let Some(missing) = recs.iter().position(|r| r.index == u32::MAX) {
            return Err(JobError::Corrupt {
                path: self.dir.clone(),
                why: format!("input point {missing} is in no tile"),
            });
        }
        Ok(PlanInput {
            recs,
            offset: self.offset,
            points_bbox: self.points_bbox,
            has_normals: self.has_normals,
            has_color: self.has_color,
        })
    }

    /// Removes the tile files.
    pub fn remove(&self) {
        for t in 0..self.tiles {
            let _ = std::fs::remove_file(tile_path(&self.dir, t));
        }
        let _ = std::fs::remove_dir(&self.dir);
    }
}
