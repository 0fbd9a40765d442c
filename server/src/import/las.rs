//! LAS / LAZ / COPC reader through the `las` crate (LAZ via its `laz` feature; COPC files are
//! LAZ 1.4 and read the same way). Coordinates come out as f64 (scale and offset applied by
//! the crate) and stay f64 here; the common offset is removed later in f64. Colours are 16-bit
//! in the format, but many writers store 8-bit values in them: if no channel exceeds 255 the
//! values are used as they are, otherwise they are scaled down by 257.

use std::path::Path;

use las::{PointDataBuilder, Reader};

use crate::normals::Orientation;

use super::ImportError;
use super::raw::RawCloud;
use super::text::malformed;

/// Points decoded per batch: large enough to amortise the call, small enough that the raw
/// record buffer (34 bytes a point for format 3) stays a few tens of MB.
const BATCH_POINTS: u64 = 1 << 20;
/// Most bytes of point records one batch decodes into: a header may declare records of up to
/// 64 KiB each, and a batch of those must not allocate gigabytes.
const BATCH_BYTES: u64 = 64 << 20;

/// Airborne LIDAR is much wider than it is tall. Such clouds, and every georeferenced one (a
/// CRS record means z is up and the scan is of the ground, from above), have their estimated
/// normals oriented upward, toward the scanner; local object scans (statues) point outward.
const FLAT_HEIGHT_RATIO: f64 = 0.25;

/// Points sampled to measure a cloud's shape.
pub(crate) const SHAPE_SAMPLE: usize = 100_000;

/// What a LAS file's header says, for the readers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LasInfo {
    pub total: u64,
    pub has_color: bool,
    /// A coordinate reference system record: georeferenced, so z is up.
    pub has_crs: bool,
}

/// The point count a LAS, LAZ or COPC file's header claims (for sizing a build before it
/// reads anything).
pub(crate) fn header_points(path: &Path) -> Result<u64, ImportError> {
    Ok(open(path)?.header().number_of_points())
}

fn open(path: &Path) -> Result<Reader, ImportError> {
    let file_bytes = std::fs::metadata(path)
        .map(|m| m.len() as usize)
        .unwrap_or(usize::MAX);
    super::laz_check::check(path, file_bytes as u64)?;
    let what = format!("cannot open a {file_bytes}-byte file (header, VLRs or LAZ chunk table)");
    contained(path, &what, || Reader::from_path(path))
}

/// Runs a call into `las`/`laz` with a panic contained: the LAZ decoder indexes its tables
/// by values read from the file and panics on some corrupt chunks (found by fuzzing), and
/// such a panic is this file's error, not the process's. `what` names the step.
fn contained<T>(
    path: &Path,
    what: &str,
    f: impl FnOnce() -> Result<T, las::Error>,
) -> Result<T, ImportError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(e)) => Err(malformed(path, format!("{what}: {e}"))),
        Err(panic) => {
            let detail = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("no message");
            Err(malformed(
                path,
                format!("{what}: the LAZ decoder failed on corrupt data ({detail})"),
            ))
        }
    }
}

/// Reads a LAS, LAZ or COPC file in batches: `each` gets every batch's positions (f64, scale
/// and offset applied) and, when the format has colour, its 16-bit colours.
pub(crate) fn read_batches(
    path: &Path,
    mut each: impl FnMut(&[[f64; 3]], &[[u16; 3]]) -> Result<(), ImportError>,
) -> Result<LasInfo, ImportError> {
    let mut reader = open(path)?;
    let header = reader.header().clone();
    let total = header.number_of_points();
    let info = LasInfo {
        total,
        has_color: header.point_format().has_color,
        has_crs: header.has_crs_vlrs(),
    };
    if usize::try_from(total).map_or(true, |n| n > u32::MAX as usize) {
        return Err(malformed(
            path,
            format!("header claims {total} points (more than 2^32 - 1)"),
        ));
    }
    let record_bytes = u64::from(header.point_format().len()).max(1);
    let file_bytes = std::fs::metadata(path).map_or(u64::MAX, |m| m.len());
    if !header.point_format().is_compressed && total.saturating_mul(record_bytes) > file_bytes {
        return Err(malformed(
            path,
            format!(
                "header claims {total} points of {record_bytes} bytes, more than the \
                 {file_bytes}-byte file holds"
            ),
        ));
    }
    let batch_points = BATCH_POINTS.min(BATCH_BYTES / record_bytes).max(1);
    let mut batch = PointDataBuilder::new().for_header(&header).build();
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut colors: Vec<[u16; 3]> = Vec::new();
    let mut read_so_far = 0u64;
    while read_so_far < total {
        let got = contained(
            path,
            &format!("reading points {read_so_far}.. of {total}"),
            || reader.fill_points(batch_points.min(total - read_so_far), &mut batch),
        )?;
        if got == 0 {
            return Err(malformed(
                path,
                format!("point data ends after {read_so_far} of {total} points"),
            ));
        }
        positions.clear();
        positions.extend(
            batch
                .x()
                .zip(batch.y())
                .zip(batch.z())
                .map(|((x, y), z)| [x, y, z]),
        );
        if positions.len() != got as usize {
            return Err(malformed(
                path,
                format!("point record batch at point {read_so_far} is short"),
            ));
        }
        colors.clear();
        if let Some(rgb) = batch.rgb() {
            colors.extend(rgb.map(|(r, g, b)| [r, g, b]));
        }
        each(&positions, &colors)?;
        read_so_far += got;
    }
    Ok(info)
}

/// The rule for a file's 16-bit colours: used as they are if no channel exceeds 255 (8-bit
/// values stored in 16 bits), else scaled down by 257.
pub(crate) fn color_to_u8(max_channel: u16) -> impl Fn(u16) -> u8 {
    move |v: u16| {
        if max_channel <= 255 {
            v as u8
        } else {
            ((v as u32 + 128) / 257) as u8
        }
    }
}

/// Reads a LAS, LAZ or COPC file.
pub(crate) fn read(path: &Path) -> Result<RawCloud, ImportError> {
    let file_bytes = std::fs::metadata(path)
        .map(|m| m.len() as usize)
        .unwrap_or(usize::MAX);
    // The header's count can lie; a file's own size bounds how many points it can hold.
    let capacity = header_points(path)?
        .min(file_bytes as u64)
        .min(u64::from(u32::MAX)) as usize;
    let mut raw = RawCloud::default();
    raw.positions.reserve(capacity);
    let mut colors16: Vec<[u16; 3]> = Vec::new();
    let info = read_batches(path, |positions, colors| {
        raw.positions.extend_from_slice(positions);
        colors16.extend_from_slice(colors);
        Ok(())
    })?;
    if info.has_color {
        let max = colors16.iter().flatten().copied().max().unwrap_or(0);
        let to_u8 = color_to_u8(max);
        raw.colors = Some(colors16.iter().map(|c| c.map(&to_u8)).collect());
    }
    let orientation = if info.has_crs || is_flat(&raw.positions) {
        Orientation::Up
    } else {
        Orientation::Outward
    };
    raw.orientation_runs = vec![(raw.positions.len(), orientation)];
    Ok(raw)
}

/// Whether a cloud is wide and low like an airborne LIDAR strip. Extents are taken between
/// the 1st and 99th percentiles of a sample, so a few stray returns far above or below do not
/// make a tile look tall.
pub(crate) fn is_flat(positions: &[[f64; 3]]) -> bool {
    let step = (positions.len() / SHAPE_SAMPLE).max(1);
    let extent = [0, 1, 2].map(|axis| {
        let mut values: Vec<f64> = positions.iter().step_by(step).map(|p| p[axis]).collect();
        values.sort_unstable_by(f64::total_cmp);
        let at = |q: f64| {
            values
                .get((values.len().saturating_sub(1) as f64 * q) as usize)
                .copied()
                .unwrap_or(0.0)
        };
        at(0.99) - at(0.01)
    });
    extent[2] < FLAT_HEIGHT_RATIO * extent[0].min(extent[1])
}
