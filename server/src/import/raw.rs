//! The f64 intermediate every format reader produces, and its merge into one [`PointCloud`].
//!
//! Readers keep coordinates in f64 so LIDAR (hundreds of thousands of feet from the origin)
//! loses nothing; only [`merge`] subtracts the common offset (the centre of the f64 bounding box
//! of all inputs) and then converts to f32.

use std::path::Path;

use crate::normals::{Orientation, Segment};

use super::text::malformed;
use super::{ImportError, PointCloud};

/// Colour given to points of inputs without colour when merged with inputs that have it.
const NEUTRAL_GREY: [u8; 3] = [128, 128, 128];

/// One input file (or one scan of a `.conf`) as read, before the offset is removed.
#[derive(Clone, Debug, Default)]
pub(crate) struct RawCloud {
    pub positions: Vec<[f64; 3]>,
    /// Normals from the file, one per point; a zero vector marks "none given".
    pub normals: Option<Vec<[f32; 3]>>,
    pub colors: Option<Vec<[u8; 3]>>,
    pub faces: Vec<[u32; 3]>,
    /// How to orient estimated normals, as consecutive runs of points (length, rule); empty
    /// means one run of [`Orientation::Outward`] over the whole cloud.
    pub orientation_runs: Vec<(usize, Orientation)>,
    /// Points dropped because a coordinate was NaN or infinite.
    pub dropped_points: usize,
    /// Faces dropped because they touched a dropped point or had fewer than 3 corners.
    pub dropped_faces: usize,
}

impl RawCloud {
    /// Drops points with a non-finite coordinate (organised PCD clouds mark missing samples
    /// with NaN, for instance) and the faces that used them; bad file normals become "none".
    pub(crate) fn drop_non_finite(&mut self) {
        if let Some(normals) = &mut self.normals {
            for normal in normals.iter_mut() {
                if !normal.iter().all(|c| c.is_finite()) {
                    *normal = [0.0; 3];
                }
            }
        }
        let finite = |p: &[f64; 3]| p.iter().all(|c| c.is_finite());
        if self.positions.iter().all(finite) {
            return;
        }
        let mut new_index = vec![u32::MAX; self.positions.len()];
        let mut kept = 0usize;
        for (slot, p) in new_index.iter_mut().zip(&self.positions) {
            if finite(p) {
                *slot = kept as u32;
                kept += 1;
            }
        }
        let keep = |i: usize| new_index[i] != u32::MAX;
        retain_indexed(&mut self.positions, keep);
        if let Some(normals) = &mut self.normals {
            retain_indexed(normals, keep);
        }
        if let Some(colors) = &mut self.colors {
            retain_indexed(colors, keep);
        }
        let mut runs = Vec::with_capacity(self.orientation_runs.len());
        let mut start = 0;
        for &(len, orientation) in &self.orientation_runs {
            let kept_in_run = (start..start + len).filter(|&i| keep(i)).count();
            runs.push((kept_in_run, orientation));
            start += len;
        }
        self.orientation_runs = runs;
        let faces_before = self.faces.len();
        self.faces = self
            .faces
            .iter()
            .filter_map(|face| {
                let mapped = face.map(|i| new_index[i as usize]);
                mapped.iter().all(|&i| i != u32::MAX).then_some(mapped)
            })
            .collect();
        self.dropped_faces += faces_before - self.faces.len();
        self.dropped_points += new_index.len() - kept;
    }

    /// Orientation runs, defaulting to one outward run over every point.
    fn runs(&self) -> Vec<(usize, Orientation)> {
        if self.orientation_runs.is_empty() {
            vec![(self.positions.len(), Orientation::Outward)]
        } else {
            self.orientation_runs.clone()
        }
    }
}

/// Keeps the elements whose index passes `keep`, in order.
fn retain_indexed<T>(items: &mut Vec<T>, keep: impl Fn(usize) -> bool) {
    let mut index = 0;
    items.retain(|_| {
        let kept = keep(index);
        index += 1;
        kept
    });
}

/// What the merge did, for reports and logs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MergeStats {
    pub dropped_points: usize,
    pub dropped_faces: usize,
    /// Points whose input had no colour while another input had (given neutral grey).
    pub grey_filled_points: usize,
}

/// Merges readers' outputs into one cloud with one common offset. Returns the cloud (normals
/// are "from the file or zero" here, one per point, or empty when no input had any), the
/// orientation segments in merged indices, and the merge statistics.
pub(crate) fn merge(
    raws: Vec<RawCloud>,
    first_path: &Path,
) -> Result<(PointCloud, Vec<Segment>, MergeStats), ImportError> {
    let total: usize = raws.iter().map(|r| r.positions.len()).sum();
    if total == 0 {
        return Err(malformed(
            first_path,
            "no points with finite coordinates in the input",
        ));
    }
    if u32::try_from(total).is_err() {
        return Err(malformed(
            first_path,
            format!("{total} points is more than 2^32 - 1"),
        ));
    }
    let (lo, hi) = bbox(&raws);
    // Half the extent is the largest local coordinate; past f32's range it would become
    // infinite (0.5 * hi - 0.5 * lo cannot overflow where hi - lo would).
    if let Some(axis) = (0..3).find(|&a| !(0.5 * hi[a] - 0.5 * lo[a] < f64::from(f32::MAX))) {
        return Err(malformed(
            first_path,
            format!(
                "the points span {:e} to {:e} along axis {axis}, more than model coordinates \
                 (f32) can hold",
                lo[axis], hi[axis]
            ),
        ));
    }
    let offset: [f64; 3] = [0, 1, 2].map(|a| {
        let centre = 0.5 * (lo[a] + hi[a]);
        if centre.is_finite() {
            centre
        } else {
            0.5 * lo[a] + 0.5 * hi[a]
        }
    });
    let any_normals = raws.iter().any(|r| r.normals.is_some());
    let any_colors = raws.iter().any(|r| r.colors.is_some());
    let any_faces = raws.iter().any(|r| !r.faces.is_empty());
    let mut cloud = PointCloud {
        offset,
        positions: Vec::with_capacity(total),
        normals: if any_normals {
            Vec::with_capacity(total)
        } else {
            Vec::new()
        },
        colors: any_colors.then(|| Vec::with_capacity(total)),
        faces: None,
    };
    let mut faces = Vec::new();
    let mut segments = Vec::new();
    let mut stats = MergeStats::default();
    for raw in raws {
        let base = cloud.positions.len();
        let n = raw.positions.len();
        stats.dropped_points += raw.dropped_points;
        stats.dropped_faces += raw.dropped_faces;
        let mut start = base;
        for (len, orientation) in raw.runs() {
            segments.push(Segment {
                range: start..start + len,
                orientation,
            });
            start += len;
        }
        faces.extend(raw.faces.iter().map(|f| f.map(|i| i + base as u32)));
        cloud.positions.extend(raw.positions.iter().map(|p| {
            [
                (p[0] - offset[0]) as f32,
                (p[1] - offset[1]) as f32,
                (p[2] - offset[2]) as f32,
            ]
        }));
        drop(raw.positions);
        if any_normals {
            match raw.normals {
                Some(normals) => cloud
                    .normals
                    .extend(normals.iter().map(|&v| unit_or_zero(v))),
                None => cloud.normals.resize(base + n, [0.0; 3]),
            }
        }
        if let Some(colors) = &mut cloud.colors {
            match raw.colors {
                Some(c) => colors.extend_from_slice(&c),
                None => {
                    colors.resize(base + n, NEUTRAL_GREY);
                    stats.grey_filled_points += n;
                }
            }
        }
    }
    if any_faces {
        cloud.faces = Some(faces);
    }
    Ok((cloud, segments, stats))
}

/// Centre of the f64 bounding box of all points of all inputs.
fn bbox(raws: &[RawCloud]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in raws.iter().flat_map(|r| &r.positions) {
        for axis in 0..3 {
            lo[axis] = lo[axis].min(p[axis]);
            hi[axis] = hi[axis].max(p[axis]);
        }
    }
    (lo, hi)
}

/// Normalises a file normal; a zero, tiny or non-finite one becomes zero ("to be computed").
pub(crate) fn unit_or_zero(v: [f32; 3]) -> [f32; 3] {
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if len.is_finite() && len > 1e-12 {
        v.map(|c| c / len)
    } else {
        [0.0; 3]
    }
}
