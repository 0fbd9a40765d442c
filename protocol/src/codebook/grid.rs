//! The log grid codebook entries are snapped to at build time: σ = 2^(k/128) for an integer
//! k, a step of 0.54 % (an error of at most 0.27 %, far below the spread of a class). An entry
//! on the grid travels as its small integer k instead of an f32, and both ends compute the
//! same f32 from k: the fractional powers come from square roots and products, which IEEE 754
//! rounds exactly, so no platform's `exp2` is involved.

/// Grid steps per factor of two.
pub const STEPS_PER_OCTAVE: i32 = 128;
/// Octaves allowed either side of 1 (f32 normals reach ±126).
const MAX_OCTAVES: i32 = 120;

/// 2^(r/128) for r in 0..128, built from 2^(2^i/128) by repeated square roots.
fn fraction(r: i32) -> f64 {
    let mut roots = [0f64; 7];
    let mut v = std::f64::consts::SQRT_2;
    for i in (0..7).rev() {
        roots[i] = v;
        v = v.sqrt();
    }
    let mut out = 1.0;
    for (i, root) in roots.iter().enumerate() {
        if (r >> i) & 1 == 1 {
            out *= root;
        }
    }
    out
}

/// The σ of grid code `k`, or `None` outside the range of normal f32.
pub fn grid_value(k: i32) -> Option<f32> {
    let octave = k.div_euclid(STEPS_PER_OCTAVE);
    if octave.abs() > MAX_OCTAVES {
        return None;
    }
    let value = fraction(k.rem_euclid(STEPS_PER_OCTAVE)) * 2f64.powi(octave);
    Some(value as f32)
}

/// The grid code of a value that lies exactly on the grid.
pub fn grid_code(value: f32) -> Option<i32> {
    if !(value.is_finite() && value > 0.0) {
        return None;
    }
    let guess = (f64::from(value).log2() * f64::from(STEPS_PER_OCTAVE)).round();
    if guess.abs() > f64::from(STEPS_PER_OCTAVE * (MAX_OCTAVES + 1)) {
        return None;
    }
    let guess = guess as i32;
    (guess - 1..=guess + 1).find(|&k| grid_value(k) == Some(value))
}

/// The nearest grid value of a positive σ (in log terms); other inputs are returned as they
/// are.
pub fn snap(value: f32) -> f32 {
    if !(value.is_finite() && value > 0.0) {
        return value;
    }
    let k = (f64::from(value).log2() * f64::from(STEPS_PER_OCTAVE)).round();
    let k = k.clamp(
        -f64::from(STEPS_PER_OCTAVE * MAX_OCTAVES),
        f64::from(STEPS_PER_OCTAVE * MAX_OCTAVES),
    ) as i32;
    grid_value(k).unwrap_or(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_exact_and_monotone() {
        assert_eq!(grid_value(0), Some(1.0));
        assert_eq!(grid_value(STEPS_PER_OCTAVE), Some(2.0));
        assert_eq!(grid_value(-STEPS_PER_OCTAVE), Some(0.5));
        let mut last = 0.0;
        for k in -3000..3000 {
            let v = grid_value(k).expect("in range");
            assert!(v > last, "k {k}");
            assert_eq!(grid_code(v), Some(k), "k {k}");
            last = v;
        }
        assert_eq!(grid_value(STEPS_PER_OCTAVE * 121), None);
    }

    #[test]
    fn snapping_is_close_and_lands_on_the_grid() {
        for v in [1e-9f32, 3.3e-4, 0.048, 1.0, 7.5, 1234.5] {
            let s = snap(v);
            assert!((s / v - 1.0).abs() < 0.003, "{v} -> {s}");
            assert!(grid_code(s).is_some());
        }
        assert_eq!(grid_code(0.3), None, "0.3 is not on the grid");
        assert_eq!(snap(0.0), 0.0);
        assert!(snap(f32::NAN).is_nan());
    }
}
