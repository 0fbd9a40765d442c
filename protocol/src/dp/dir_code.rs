//! The 4-byte frame of a DP record (§4.1): the polar angles (θ, φ) of û_p and of v̂_p, a byte
//! each. θ ∈ [0, π] uses the 256 grid points `k·π/255` (both poles exact), φ ∈ [0, 2π) the
//! points `k·2π/256`. Decoding reads sin/cos from 256-entry tables and re-orthonormalizes:
//! û is taken as decoded, n̂ = normalize(û × v̂′) and v̂ = n̂ × û, so the frame is exactly
//! orthonormal and right-handed whatever the bytes are.
//!
//! The encoder does better than rounding each angle: it tries floor/ceil of all four angles and
//! both signs of the frame ((û, v̂) and (−û, −v̂) describe the same DP: the rectangle is
//! symmetric and eq. 5.3 is even in (u, v)) and keeps the candidate whose decoded normal is
//! closest to the true one, then whose û is. The normal carries the shading, so it gets the
//! first say.

use std::f32::consts::PI;

use glam::Vec3;

/// sin/cos of every θ and φ code, computed once in f64.
#[derive(Clone, Debug)]
pub struct FrameTables {
    sin_theta: [f32; 256],
    cos_theta: [f32; 256],
    sin_phi: [f32; 256],
    cos_phi: [f32; 256],
}

impl Default for FrameTables {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameTables {
    pub fn new() -> Self {
        let mut tables = Self {
            sin_theta: [0.0; 256],
            cos_theta: [0.0; 256],
            sin_phi: [0.0; 256],
            cos_phi: [0.0; 256],
        };
        for k in 0..256 {
            let theta = k as f64 * std::f64::consts::PI / 255.0;
            let phi = k as f64 * std::f64::consts::TAU / 256.0;
            tables.sin_theta[k] = theta.sin() as f32;
            tables.cos_theta[k] = theta.cos() as f32;
            tables.sin_phi[k] = phi.sin() as f32;
            tables.cos_phi[k] = phi.cos() as f32;
        }
        tables
    }

    /// Unit vector of the codes (θ, φ).
    pub fn direction(&self, theta_code: u8, phi_code: u8) -> Vec3 {
        let (t, p) = (usize::from(theta_code), usize::from(phi_code));
        let sin_theta = self.sin_theta[t];
        Vec3::new(
            self.cos_phi[p] * sin_theta,
            self.sin_phi[p] * sin_theta,
            self.cos_theta[t],
        )
    }

    /// (û, v̂) of the four frame bytes, orthonormal with n̂ = û × v̂.
    pub fn decode(&self, bytes: [u8; 4]) -> (Vec3, Vec3) {
        let dir_u = self.direction(bytes[0], bytes[1]);
        let raw_v = self.direction(bytes[2], bytes[3]);
        let normal = dir_u.cross(raw_v);
        let normal = if normal.length_squared() > 1e-12 {
            normal.normalize()
        } else {
            dir_u.any_orthonormal_vector()
        };
        (dir_u, normal.cross(dir_u))
    }

    /// The four frame bytes for an orthonormal (û, v̂), chosen as the module doc says.
    pub fn encode(&self, dir_u: Vec3, dir_v: Vec3) -> [u8; 4] {
        let normal = dir_u.cross(dir_v).normalize_or_zero();
        let mut best = [0u8; 4];
        let mut best_cost = f32::INFINITY;
        for sign in [1.0f32, -1.0] {
            let cand_u = angle_candidates(dir_u * sign);
            let cand_v = angle_candidates(dir_v * sign);
            for &(tu, pu) in &cand_u {
                for &(tv, pv) in &cand_v {
                    let bytes = [tu, pu, tv, pv];
                    let (du, dv) = self.decode(bytes);
                    let normal_error = 1.0 - du.cross(dv).dot(normal);
                    let u_error = 1.0 - (du.dot(dir_u * sign));
                    let cost = normal_error * 4.0 + u_error;
                    if cost < best_cost {
                        best_cost = cost;
                        best = bytes;
                    }
                }
            }
        }
        best
    }
}

/// Floor and ceil codes of θ and φ of a unit vector: four (θ, φ) pairs.
fn angle_candidates(dir: Vec3) -> [(u8, u8); 4] {
    let theta = dir.z.clamp(-1.0, 1.0).acos();
    let phi = dir.y.atan2(dir.x).rem_euclid(2.0 * PI);
    let t = theta / PI * 255.0;
    let p = phi / (2.0 * PI) * 256.0;
    let t_lo = t.floor().clamp(0.0, 255.0) as u8;
    let t_hi = t.ceil().clamp(0.0, 255.0) as u8;
    // φ wraps: code 256 is code 0.
    let p_lo = (p.floor() as i32).rem_euclid(256) as u8;
    let p_hi = (p.ceil() as i32).rem_euclid(256) as u8;
    [(t_lo, p_lo), (t_lo, p_hi), (t_hi, p_lo), (t_hi, p_hi)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poles_are_exact_and_the_equator_within_half_a_step() {
        let tables = FrameTables::new();
        // θ = π/2 falls between codes 127 and 128 (the grid holds both poles): ≤ π/510 off.
        let (u, v) = tables.decode(tables.encode(Vec3::X, Vec3::Y));
        let half_step = std::f32::consts::PI / 510.0 + 1e-6;
        assert!(u.dot(Vec3::X).abs().acos() <= half_step, "{u:?}");
        assert!(u.cross(v).dot(Vec3::Z).acos() <= 2.0 * half_step, "{v:?}");
        let (u, v) = tables.decode(tables.encode(Vec3::Z, Vec3::NEG_X));
        assert!((u - Vec3::Z).length() < 1e-6);
        assert!(u.cross(v).dot(Vec3::NEG_Y) > 1.0 - 1e-4);
    }

    #[test]
    fn degenerate_bytes_still_give_a_frame() {
        let tables = FrameTables::new();
        let (u, v) = tables.decode([0, 0, 0, 0]);
        assert!(
            (u.length() - 1.0).abs() < 1e-6
                && u.dot(v).abs() < 1e-6
                && (v.length() - 1.0).abs() < 1e-6
        );
    }
}
