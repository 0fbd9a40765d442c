//! First and second moments of 3-D samples, accumulated in f64 about a caller-chosen origin
//! (a point near the data) so the covariance suffers no cancellation even for LIDAR extents.

use glam::DVec3;

/// Count, sum and sum of outer products of samples `d` (relative to some origin).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments3 {
    pub count: u64,
    pub sum: [f64; 3],
    /// xx, yy, zz, xy, xz, yz.
    pub sum_sq: [f64; 6],
}

impl Moments3 {
    #[inline(always)]
    pub fn add(&mut self, d: [f32; 3]) {
        let [x, y, z] = d.map(f64::from);
        self.count += 1;
        self.sum[0] += x;
        self.sum[1] += y;
        self.sum[2] += z;
        self.sum_sq[0] += x * x;
        self.sum_sq[1] += y * y;
        self.sum_sq[2] += z * z;
        self.sum_sq[3] += x * y;
        self.sum_sq[4] += x * z;
        self.sum_sq[5] += y * z;
    }

    /// Adds a sample given in f64 (colour and normal statistics).
    #[inline(always)]
    pub fn add_f64(&mut self, d: DVec3) {
        self.count += 1;
        self.sum[0] += d.x;
        self.sum[1] += d.y;
        self.sum[2] += d.z;
        self.sum_sq[0] += d.x * d.x;
        self.sum_sq[1] += d.y * d.y;
        self.sum_sq[2] += d.z * d.z;
        self.sum_sq[3] += d.x * d.y;
        self.sum_sq[4] += d.x * d.z;
        self.sum_sq[5] += d.y * d.z;
    }

    pub fn merge(mut self, other: &Moments3) -> Moments3 {
        self.count += other.count;
        for (a, b) in self.sum.iter_mut().zip(other.sum) {
            *a += b;
        }
        for (a, b) in self.sum_sq.iter_mut().zip(other.sum_sq) {
            *a += b;
        }
        self
    }

    /// The moments of the samples of `self` that are not in `part` (a subset of them).
    pub fn minus(&self, part: &Moments3) -> Moments3 {
        let mut out = *self;
        out.count = self.count.saturating_sub(part.count);
        for (a, b) in out.sum.iter_mut().zip(part.sum) {
            *a -= b;
        }
        for (a, b) in out.sum_sq.iter_mut().zip(part.sum_sq) {
            *a -= b;
        }
        out
    }

    /// The same moments about an origin moved by `delta` (samples d become d − delta).
    pub fn shifted(&self, delta: DVec3) -> Moments3 {
        let n = self.count as f64;
        let [sx, sy, sz] = self.sum;
        let (dx, dy, dz) = (delta.x, delta.y, delta.z);
        let s = self.sum_sq;
        Moments3 {
            count: self.count,
            sum: [sx - n * dx, sy - n * dy, sz - n * dz],
            sum_sq: [
                s[0] - 2.0 * dx * sx + n * dx * dx,
                s[1] - 2.0 * dy * sy + n * dy * dy,
                s[2] - 2.0 * dz * sz + n * dz * dz,
                s[3] - dx * sy - dy * sx + n * dx * dy,
                s[4] - dx * sz - dz * sx + n * dx * dz,
                s[5] - dy * sz - dz * sy + n * dy * dz,
            ],
        }
    }

    /// Mean relative to the accumulation origin (zero when empty).
    pub fn mean(&self) -> DVec3 {
        if self.count == 0 {
            return DVec3::ZERO;
        }
        DVec3::from_array(self.sum) / self.count as f64
    }

    /// Population covariance (divided by the count), row-major and symmetric.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        if self.count == 0 {
            return [[0.0; 3]; 3];
        }
        let n = self.count as f64;
        let m = self.mean();
        let s = self.sum_sq;
        let xx = s[0] / n - m.x * m.x;
        let yy = s[1] / n - m.y * m.y;
        let zz = s[2] / n - m.z * m.z;
        let xy = s[3] / n - m.x * m.y;
        let xz = s[4] / n - m.x * m.z;
        let yz = s[5] / n - m.y * m.z;
        // Rounding can leave a tiny negative variance for identical samples.
        [
            [xx.max(0.0), xy, xz],
            [xy, yy.max(0.0), yz],
            [xz, yz, zz.max(0.0)],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covariance_of_two_points() {
        let mut m = Moments3::default();
        m.add([1.0, 0.0, 0.0]);
        m.add([-1.0, 0.0, 2.0]);
        assert_eq!(m.mean(), DVec3::new(0.0, 0.0, 1.0));
        let c = m.covariance();
        assert_eq!(c[0][0], 1.0);
        assert_eq!(c[2][2], 1.0);
        assert_eq!(c[0][2], -1.0);
        let merged = Moments3::default().merge(&m).merge(&m);
        assert_eq!(merged.covariance(), c);
        let mut direct = Moments3::default();
        direct.add([0.5, -1.0, -2.0]);
        direct.add([-1.5, -1.0, 0.0]);
        let shifted = m.shifted(DVec3::new(0.5, 1.0, 2.0));
        assert_eq!(
            (shifted.count, shifted.sum, shifted.sum_sq),
            (direct.count, direct.sum, direct.sum_sq)
        );
    }
}
