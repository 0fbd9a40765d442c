//! Area-weighted vertex normals of a triangle mesh: each face adds its (unnormalised) cross
//! product, whose length is twice its area, to its three corners. Consistent face winding gives
//! consistently oriented normals, so these need no further orientation.

/// Writes area-weighted normals into the vertices whose normal is still zero. Returns how
/// many were filled; unreferenced vertices (and those touching only degenerate faces) stay
/// zero for the kNN estimate.
pub(crate) fn fill_area_weighted(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    normals: &mut [[f32; 3]],
) -> usize {
    let mut sums = vec![[0.0f64; 3]; positions.len()];
    for face in faces {
        let [a, b, c] = face.map(|i| positions.get(i as usize).map(|p| p.map(f64::from)));
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            continue;
        };
        let n = super::eigen::cross(
            [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
            [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        );
        for &i in face {
            let s = &mut sums[i as usize];
            s[0] += n[0];
            s[1] += n[1];
            s[2] += n[2];
        }
    }
    let mut filled = 0;
    for (normal, sum) in normals.iter_mut().zip(&sums) {
        if *normal != [0.0; 3] {
            continue;
        }
        let len = (sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]).sqrt();
        if len > 0.0 && len.is_finite() {
            *normal = sum.map(|c| (c / len) as f32);
            filled += 1;
        }
    }
    filled
}
