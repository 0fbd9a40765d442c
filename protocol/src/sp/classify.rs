//! Nearest σ class of a node (thesis §4.2.1).
//!
//! Standard deviations of a hierarchy span orders of magnitude (a root's σ_p is the model
//! size, a leaf's a fraction of the sample spacing), so "nearest" is measured in log space:
//! `Σ_i (ln σ_i − ln c_i)²`. This weighs a 10 % error the same at every level; a Euclidean
//! distance is dominated by the large nodes and lets a small node land on a class many times
//! its size or a tiny fraction of it. Values are floored at
//! [`SIGMA_FLOOR`] before the logarithm, so zeros and NaN do not poison the search.
//!
//! The search sorts the classes by their first log component and walks outwards from the
//! query's position in that order, stopping once the first component alone is farther than the
//! best match so far; with the descending σ of a codebook this visits a small fraction of it.

/// Smallest σ used in the log distance.
pub const SIGMA_FLOOR: f32 = 1e-30;

fn log_sigma<const D: usize>(sigma: [f32; D]) -> [f32; D] {
    sigma.map(|s| s.max(SIGMA_FLOOR).ln())
}

/// A codebook prepared for nearest-class queries.
#[derive(Clone, Debug, PartialEq)]
pub struct LogNearest<const D: usize> {
    /// (log σ, class index), sorted by log σ[0].
    entries: Vec<([f32; D], u16)>,
}

impl<const D: usize> LogNearest<D> {
    /// Only the first `max_classes` entries are addressable by the class field and used.
    pub fn new(codebook: &[[f32; D]], max_classes: usize) -> Self {
        let mut entries: Vec<([f32; D], u16)> = codebook
            .iter()
            .take(max_classes.min(usize::from(u16::MAX) + 1))
            .enumerate()
            .map(|(i, c)| (log_sigma(*c), i as u16))
            .collect();
        entries.sort_by(|a, b| a.0[0].total_cmp(&b.0[0]));
        Self { entries }
    }

    /// Index of the class nearest to `sigma` in log space; 0 for an empty codebook (which a
    /// decoder then rejects as out of range).
    pub fn nearest(&self, sigma: [f32; D]) -> u16 {
        let query = log_sigma(sigma);
        let dist2 = |c: &[f32; D]| {
            c.iter()
                .zip(&query)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
        };
        let start = self.entries.partition_point(|e| e.0[0] < query[0]);
        let mut best = (f32::INFINITY, 0u16);
        // Ties go to the lower class index so the result does not depend on sort order.
        let consider = |best: &mut (f32, u16), e: &([f32; D], u16)| {
            let d = dist2(&e.0);
            if d < best.0 || (d == best.0 && e.1 < best.1) {
                *best = (d, e.1);
            }
        };
        for e in &self.entries[start..] {
            let gap = e.0[0] - query[0];
            if gap * gap > best.0 {
                break;
            }
            consider(&mut best, e);
        }
        for e in self.entries[..start].iter().rev() {
            let gap = query[0] - e.0[0];
            if gap * gap > best.0 {
                break;
            }
            consider(&mut best, e);
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_force<const D: usize>(codebook: &[[f32; D]], sigma: [f32; D]) -> u16 {
        let q = log_sigma(sigma);
        let mut best = (f32::INFINITY, 0u16);
        for (i, c) in codebook.iter().enumerate() {
            let d: f32 = log_sigma(*c)
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            if d < best.0 {
                best = (d, i as u16);
            }
        }
        best.1
    }

    #[test]
    fn log_distance_prefers_relative_match() {
        // 0.01 is 5x from 0.05 and 100x from 1e-4: Euclidean distance would pick 1e-4
        // (|0.01 - 1e-4| < |0.01 - 0.05|), the log distance picks 0.05.
        let codebook = [[1.0f32], [0.05], [1e-4]];
        let nearest = LogNearest::new(&codebook, 4096);
        assert_eq!(nearest.nearest([0.01]), 1);
        assert_eq!(nearest.nearest([1e-5]), 2);
        assert_eq!(nearest.nearest([0.0]), 2);
        assert_eq!(nearest.nearest([f32::NAN]), 2);
    }

    #[test]
    fn pruned_search_equals_brute_force() {
        // A deterministic spread of descending 3-vectors over six decades.
        let mut state = 0x2545_f491u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state as f32 / u32::MAX as f32) * 14.0 - 12.0
        };
        let mut codebook = Vec::new();
        for _ in 0..500 {
            let mut v = [next().exp(), next().exp(), next().exp()];
            v.sort_by(|a, b| b.total_cmp(a));
            codebook.push(v);
        }
        let nearest = LogNearest::new(&codebook, 4096);
        for _ in 0..300 {
            let q = [next().exp(), next().exp(), next().exp()];
            assert_eq!(nearest.nearest(q), brute_force(&codebook, q));
        }
    }

    #[test]
    fn only_addressable_classes_are_used() {
        let codebook = [[1.0f32], [2.0], [100.0]];
        assert_eq!(LogNearest::new(&codebook, 2).nearest([100.0]), 1);
        assert_eq!(LogNearest::<1>::new(&[], 2).nearest([1.0]), 0);
    }
}
