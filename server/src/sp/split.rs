//! One split of the hierarchy (thesis §3.2.1): 2-means with the Mahalanobis metric, then the
//! Euclidean one if a side ends outside 30–70 %, then the median along f¹ if that also fails.
//! The median fallback bounds every child to ⌈n/2⌉ ≤ 0.7·n points, so the depth stays below
//! log_{1/0.7}(n) and heap node ids never run out. Points are partitioned in place.

use glam::DVec3;
use rayon::prelude::*;

use super::eigen::sym_eigen3;
use super::kmeans2::{
    Assign, Euclidean, Mahalanobis, euclidean_2means, mahalanobis_2means, offset,
};
use super::moments::Moments3;

/// A point during the build: its position and its index in the input (16 bytes, so the
/// partitioning swaps one aligned record).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct PointRec {
    pub pos: [f32; 3],
    pub index: u32,
}

/// Which rule produced a split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SplitKind {
    Mahalanobis,
    Euclidean,
    Median,
}

const PARALLEL_MOMENTS_MIN: usize = 1 << 16;
/// Nodes larger than this train their 2-means on a regular subsample of about
/// `TRAINING_SAMPLE` points and only the final assignment (the partition) sees every point.
/// Centres and covariances from 64 K points are within a fraction of a percent of the full
/// ones, and the top levels no longer stream the whole cloud from memory 30–60 times each.
const SUBSAMPLE_ABOVE: usize = 1 << 17;
const TRAINING_SAMPLE: usize = 1 << 16;

/// Splits `recs` in place into `recs[..k]` and `recs[k..]` and returns `k` with the rule used;
/// `None` when the points span no more than `sigma_floor` (identical points cannot be split).
pub fn split_points(recs: &mut [PointRec], sigma_floor: f64) -> Option<(usize, SplitKind)> {
    let n = recs.len();
    if n < 2 {
        return None;
    }
    let origin = recs[0].pos;
    let rough = moments(recs, origin);
    let eigen = sym_eigen3(rough.covariance());
    let sigma1 = eigen.values[0].max(0.0).sqrt();
    // Also catches a NaN σ (which the builder's input check rules out).
    if sigma1.partial_cmp(&sigma_floor) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Everything below works in node-centred f32 coordinates.
    let origin_f64 = DVec3::from_array(origin.map(f64::from));
    let centre = (origin_f64 + rough.mean()).as_vec3().to_array();
    // The same moments about the f32 centre, by the parallel-axis shift rather than a pass.
    let node = rough.shifted(DVec3::from_array(centre.map(f64::from)) - origin_f64);
    // Initial centres μ ± ½σ¹f¹ (§3.2.1).
    let half = (eigen.vectors[0] * (0.5 * sigma1)).as_vec3().to_array();
    let initial = [half, half.map(|h| -h)];

    let sample: Option<Vec<PointRec>> =
        (n > SUBSAMPLE_ABOVE).then(|| recs.iter().step_by(n / TRAINING_SAMPLE).copied().collect());
    let train_node = sample.as_deref().map_or(node, |s| moments(s, centre));

    if let Some(init) = Mahalanobis::initial(initial, train_node.covariance(), sigma_floor) {
        let rule = mahalanobis_2means(
            sample.as_deref().unwrap_or(recs),
            centre,
            &train_node,
            init,
            sigma_floor,
        );
        if let Some(k) = balanced_partition(recs, centre, &rule) {
            return Some((k, SplitKind::Mahalanobis));
        }
    }
    let rule = euclidean_2means(
        sample.as_deref().unwrap_or(recs),
        centre,
        &train_node,
        Euclidean::new(initial),
    );
    if let Some(k) = balanced_partition(recs, centre, &rule) {
        return Some((k, SplitKind::Euclidean));
    }
    let axis = eigen.vectors[0].as_vec3().to_array();
    let key = |r: &PointRec| {
        let d = offset(r.pos, centre);
        d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2]
    };
    let k = n / 2;
    recs.select_nth_unstable_by(k, |a, b| key(a).total_cmp(&key(b)));
    Some((k, SplitKind::Median))
}

/// Partitions by `rule` (left first) and returns the split if both sides hold 30–70 %.
fn balanced_partition(
    recs: &mut [PointRec],
    centre: [f32; 3],
    rule: &impl Assign,
) -> Option<usize> {
    let n = recs.len();
    let k = partition(recs, |r| !rule.goes_right(offset(r.pos, centre)));
    (10 * k >= 3 * n && 10 * k <= 7 * n).then_some(k)
}

fn moments(recs: &[PointRec], origin: [f32; 3]) -> Moments3 {
    let seq = |chunk: &[PointRec]| {
        let mut m = Moments3::default();
        for r in chunk {
            m.add(offset(r.pos, origin));
        }
        m
    };
    if recs.len() >= PARALLEL_MOMENTS_MIN {
        // Summed in chunk order (see `kmeans2::run_pass`): the same bits on every run.
        let parts: Vec<Moments3> = recs.par_chunks(1 << 14).map(seq).collect();
        parts.iter().fold(Moments3::default(), |a, b| a.merge(b))
    } else {
        seq(recs)
    }
}

/// Moves the records for which `left` holds to the front; returns how many there are.
pub(super) fn partition(recs: &mut [PointRec], left: impl Fn(&PointRec) -> bool) -> usize {
    let (mut i, mut j) = (0, recs.len());
    loop {
        while i < j && left(&recs[i]) {
            i += 1;
        }
        while i < j && !left(&recs[j - 1]) {
            j -= 1;
        }
        if i >= j {
            return i;
        }
        recs.swap(i, j - 1);
        i += 1;
        j -= 1;
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Build records of `points`, indexed in order (also used by the octree tests).
    pub(in crate::sp) fn recs(points: &[[f32; 3]]) -> Vec<PointRec> {
        points
            .iter()
            .enumerate()
            .map(|(i, &pos)| PointRec {
                pos,
                index: i as u32,
            })
            .collect()
    }

    #[test]
    fn two_clusters_split_apart() {
        let mut points = Vec::new();
        for i in 0..50 {
            let t = i as f32 * 0.01;
            points.push([t, 0.0, 0.0]);
            points.push([t, 0.0, 5.0]);
        }
        let mut r = recs(&points);
        let (k, kind) = split_points(&mut r, 1e-9).unwrap();
        assert_eq!((k, kind), (50, SplitKind::Mahalanobis));
        let z0 = r[0].pos[2];
        assert!(r[..k].iter().all(|p| p.pos[2] == z0));
    }

    #[test]
    fn identical_points_do_not_split() {
        let mut r = recs(&[[1.0, 2.0, 3.0]; 40]);
        assert_eq!(split_points(&mut r, 1e-9), None);
    }

    #[test]
    fn skewed_input_falls_back_to_median() {
        let mut points = vec![[0.0f32, 0.0, 0.0]; 95];
        points.extend([[1.0, 0.0, 0.0]; 5]);
        let mut r = recs(&points);
        assert_eq!(split_points(&mut r, 1e-9).unwrap(), (50, SplitKind::Median));
    }

    #[test]
    fn partition_keeps_every_record() {
        let mut r = recs(
            &(0..1000)
                .map(|i| [((i * 7919) % 1000) as f32, 0.0, 0.0])
                .collect::<Vec<_>>(),
        );
        let k = partition(&mut r, |p| p.pos[0] < 300.0);
        assert_eq!(k, 300);
        assert!(
            r[..k].iter().all(|p| p.pos[0] < 300.0) && r[k..].iter().all(|p| p.pos[0] >= 300.0)
        );
        let mut ids: Vec<u32> = r.iter().map(|p| p.index).collect();
        ids.sort_unstable();
        assert!(ids.iter().enumerate().all(|(i, &id)| id as usize == i));
    }
}
