//! The light a shadow computation is for: a point light (a sphere of some radius for soft
//! shadows, §7.3) or a directional one (the sun: a sphere of some angular radius, far away).

use glam::Vec3;

use super::ShadowError;

/// Where the light is and how large it is, in model-local coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// A spherical light at `position`; `radius_m == 0` is a point light (hard shadows only).
    Point { position: Vec3, radius_m: f32 },
    /// A light at infinity in direction `toward` (from the model to the light), seen under an
    /// angular radius `angular_radius_rad` (0: hard shadows only).
    Directional {
        toward: Vec3,
        angular_radius_rad: f32,
    },
}

/// The largest angular radius a directional light may have: a quarter turn would light the
/// whole hemisphere, and the cylinder approximation of the light cone is meaningless past it.
pub const MAX_ANGULAR_RADIUS_RAD: f32 = 0.5;

impl Light {
    /// Checks that the light is finite and its size usable; directional `toward` is made unit.
    pub fn validated(self) -> Result<Self, ShadowError> {
        match self {
            Light::Point { position, radius_m } => {
                if !position.is_finite() {
                    return Err(ShadowError::BadLight("the light position is not finite"));
                }
                if !(radius_m.is_finite() && radius_m >= 0.0) {
                    return Err(ShadowError::BadLight(
                        "the light radius must be a finite number ≥ 0",
                    ));
                }
                Ok(self)
            }
            Light::Directional {
                toward,
                angular_radius_rad,
            } => {
                let length = toward.length();
                if !(length.is_finite() && length > 1e-12) {
                    return Err(ShadowError::BadLight(
                        "the light direction must be finite and non-zero",
                    ));
                }
                if !(angular_radius_rad.is_finite()
                    && (0.0..=MAX_ANGULAR_RADIUS_RAD).contains(&angular_radius_rad))
                {
                    return Err(ShadowError::BadLight(
                        "the light's angular radius must be within 0..=0.5 rad",
                    ));
                }
                Ok(Light::Directional {
                    toward: toward / length,
                    angular_radius_rad,
                })
            }
        }
    }

    /// Whether the light has a size (soft shadows are defined).
    pub fn is_area(&self) -> bool {
        match *self {
            Light::Point { radius_m, .. } => radius_m > 0.0,
            Light::Directional {
                angular_radius_rad, ..
            } => angular_radius_rad > 0.0,
        }
    }

    /// The light's centre and radius as seen from `p`. A directional light becomes a sphere
    /// `far_m` away along its direction (`far_m` is beyond the model, so every occluder lies
    /// between), with the radius its angular size subtends there.
    pub fn sphere_from(&self, p: Vec3, far_m: f32) -> (Vec3, f32) {
        match *self {
            Light::Point { position, radius_m } => (position, radius_m),
            Light::Directional {
                toward,
                angular_radius_rad,
            } => (p + toward * far_m, far_m * angular_radius_rad.tan()),
        }
    }
}

/// `count` directions spread evenly over the unit sphere (a Fibonacci lattice): the sample
/// points of a spherical light are its centre plus its radius times these (§7.4 uses 40).
pub fn sphere_samples(count: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / count as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f32;
            Vec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}
